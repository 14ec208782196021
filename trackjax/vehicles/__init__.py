"""Vehicle models: quarter_car.py (seed 003), inplane.py (seeds 000 and 001, the half-car
rig), platform.py (seed 002), with their components kinematics.py, track.py, suspension.py
and stations.py. Their public names are exported by trackjax/__init__.py."""
