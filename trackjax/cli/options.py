"""Shared pieces of the trackjax command: the help formatter, validated number types
(the error names the option and its allowed range), JAX start-up, --quiet and progress."""

from __future__ import annotations

import argparse

__all__ = ["HelpFormatter", "number", "count", "nonneg", "enable_x64", "start_jax", "progress_of",
           "add_quiet", "subparser", "add_no_cache", "start_cache"]


# ----------------------------------------------------------------------------- options
class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Descriptions and epilogs as written (examples keep their lines), and "(default: X)"
    after every option's help unless the help already says its default or it has none."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or any(action.default is v for v in (None, False, argparse.SUPPRESS)):
            return text
        return super()._get_help_string(action)


def number(name, integer=False, minimum=0.0, open_lo=True):
    """argparse ``type`` for a finite number (``integer``: an int) above ``minimum``
    (``open_lo``: strictly above, else at least); the error names the option and range."""

    def conv(text):
        try:
            v = int(text) if integer else float(text)
        except ValueError as exc:
            kind = "an integer" if integer else "a number"
            raise argparse.ArgumentTypeError(f"{name} = {text!r} is not {kind}") from exc
        bad = (v <= minimum if open_lo else v < minimum) or v != v or v == float("inf")
        if bad:
            rng = f"> {minimum:g}" if open_lo else f">= {minimum:g}"
            raise argparse.ArgumentTypeError(f"{name} = {text!r}; allowed range: {rng} (finite)")
        return v

    return conv


def count(name, minimum=1):
    """argparse ``type`` for an integer >= ``minimum`` (the error names ``name``)."""
    return number(name, integer=True, minimum=minimum, open_lo=False)


def nonneg(name):
    """argparse ``type`` for a finite number >= 0 (the error names ``name``)."""
    return number(name, minimum=0.0, open_lo=False)


def enable_x64():
    """Switch JAX to float64 (before any array is made)."""
    import jax

    jax.config.update("jax_enable_x64", True)


def add_no_cache(p) -> None:
    """The ``--no-cache`` option (JAX's persistent compilation cache, trackjax/cache.py)."""
    p.add_argument("--no-cache", action="store_true",
                   help="do not read or write compiled programs in the persistent "
                        "compilation cache (default: on, in $TRACKJAX_CACHE_DIR or "
                        "~/.cache/trackjax/jax; TRACKJAX_CACHE_DIR=off also turns it off)")


def start_cache(args):
    """Turn JAX's persistent compilation cache on unless ``--no-cache``; its folder."""
    from trackjax.cache import enable_compilation_cache

    return enable_compilation_cache(not getattr(args, "no_cache", False))


def start_jax():
    """One CPU device per core (before any JAX computation), then float64."""
    from trackjax.batch import use_all_cores

    n = use_all_cores()
    enable_x64()
    return n


def progress_of(args):
    """The progress reporter of a command: a Progress bar, silent with --quiet."""
    from trackjax.progress import Progress

    return Progress(quiet=getattr(args, "quiet", False))


def add_quiet(p) -> None:
    """Add ``--quiet`` (no progress messages or bars) to parser ``p``."""
    p.add_argument("--quiet", action="store_true",
                   help="no progress messages or bars (results are still printed)")


def subparser(sub, name, help, epilog, description=None):
    """A subcommand ``name`` of ``sub`` with its help, plain-text description and example."""
    return sub.add_parser(name, help=help, description=description or help[:1].upper() + help[1:],
                          epilog="example:\n" + epilog, formatter_class=HelpFormatter)
