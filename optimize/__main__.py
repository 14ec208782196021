"""``python -m optimize [STUDY] [--list] [--out DIR] [--fresh] [--tiny] [--quiet] [--no-cache]``.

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

from trackjax.cli import OPTIMIZE_EPILOG, HelpFormatter, add_optimize_arguments, run_guarded
from trackjax.cli.options import add_no_cache, start_cache


def main(argv=None) -> int:
    """The same command as ``trackjax optimize`` (options and run in trackjax/cli/commands.py); a
    user error exits with status 2 and a message, as there."""
    ap = argparse.ArgumentParser(
        prog="python -m optimize", formatter_class=HelpFormatter, epilog=OPTIMIZE_EPILOG,
        description="Run a design study of optimize/studies/ (the same as trackjax optimize).")
    add_optimize_arguments(ap)
    add_no_cache(ap)
    args = ap.parse_args(argv)
    start_cache(args)  # JAX's persistent compilation cache (trackjax/cache.py)
    return run_guarded(args.func, args, "python -m optimize")


if __name__ == "__main__":
    sys.exit(main())
