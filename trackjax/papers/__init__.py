"""Computations of the seed-paper reproductions: every function here returns numbers.

One module per study: seed000 (sinusoidal inputs, Solomon & Padmanabhan 2011), seed001
(tracked-vehicle ride safety, Han et al. 2017) with seed001_claims (its claims and
verdicts), seed002 (2S1 platform over an obstacle), seed003 (quarter-car DLC, Model 1 vs
Model 2) and halfcar_validation (the in-plane model against the half-car drop rig). Their
markdown, figures and results JSON are written by ``trackjax reproduce ...``
(trackjax/reproduce/). Not to be confused with optimize/studies/ (design studies).
"""
