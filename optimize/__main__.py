"""``python -m optimize [STUDY.toml] [--out DIR] [--fresh]``: run one study end to end.

Without a study the built-in default runs (optimize/studies/default.toml: the seed-003
quarter car, orifice areas A12, A13 and charge pressure p0 for minimum DLC on ISO classes
C-E under a stroke constraint, small size: about 2 minutes on 2 cores). Writes
results.json, report.md and figures to DIR (default optimize_out/<study name>) and prints
the optimum against the baseline design. A study whose checkpoint exists in DIR resumes
from it (``--fresh`` starts over; ``--tiny`` runs a smoke-test size).
"""

from __future__ import annotations

import argparse
import sys

from trackjax.cli import add_optimize_arguments, run_optimize


def main(argv=None) -> int:
    """The same command as ``trackjax optimize`` (options and run in trackjax/cli.py)."""
    ap = argparse.ArgumentParser(prog="python -m optimize", description=__doc__.split("\n")[0])
    add_optimize_arguments(ap)
    return run_optimize(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
