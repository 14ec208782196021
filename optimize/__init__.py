"""Design optimisation on top of trackjax's public API: design variables on explicit
parameter paths (design.py), objectives over road seeds and speeds (objectives.py), the
gradient runner (run.py), gradient-free comparisons (gradient_free.py), studies (study.py,
studies/*.toml) and their reports (report.py); ``python -m optimize`` runs one study."""
