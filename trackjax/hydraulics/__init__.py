"""Hydraulic and gas laws shared by the struts and units: accumulator gas (ideal
polytropic and real-gas nitrogen), restrictions (orifices, damping tubes, valves), friction
(Stribeck, Coulomb, viscous), end stops, the strut force laws of seed 003, and the smooth
replacements of their switching functions (``smooth``). Each module states its equations
and sources."""
