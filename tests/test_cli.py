"""The `trackjax` command: main job on reduced size, and bad input at the boundary."""

import pytest

from trackjax.cli import main


def test_simulate_quarter_car_prints_table_and_writes_figure(tmp_path, capsys):
    rc = main(["simulate", "quarter-car", "--seeds", "2", "--duration", "6", "--settle", "1",
               "--out", str(tmp_path)])
    assert rc == 0
    out = capsys.readouterr().out
    for metric in ("dlc", "body_acc_wk_rms", "absorbed_power", "stroke_rms"):
        assert metric in out
    assert (tmp_path / "quarter_car.png").stat().st_size > 10_000


@pytest.mark.parametrize("argv,match", [
    (["--speed-kmh", "-5"], "--speed-kmh"),
    (["--speed-kmh", "0"], "--speed-kmh"),
    (["--dt", "0"], "--dt"),
    (["--seeds", "0"], "--seeds"),
    (["--road-class", "Z"], "--road-class"),
    (["--strut", "model3"], "--strut"),
])
def test_simulate_rejects_bad_options(argv, match, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "quarter-car", *argv])
    assert exc.value.code == 2
    assert match in capsys.readouterr().err


def test_bad_values_inside_the_run_exit_2_with_message(tmp_path, capsys):
    rc = main(["simulate", "quarter-car", "--seeds", "1", "--duration", "2", "--settle", "3",
               "--out", str(tmp_path)])
    assert rc == 2
    assert "settle" in capsys.readouterr().err


def test_calibrate_rejects_missing_file_and_unknown_format(tmp_path, capsys):
    report = str(tmp_path / "r.json")
    assert main(["calibrate", str(tmp_path / "nope.csv"), "--report", report]) == 2
    assert "DATA" in capsys.readouterr().err
    bad = tmp_path / "odd.csv"
    bad.write_text("a,b,c\n1,2,3\n")
    assert main(["calibrate", str(bad), "--report", str(tmp_path / "r.json")]) == 2
    assert "--columns" in capsys.readouterr().err


def test_reproduce_options_are_validated():
    from trackjax.cli import build_parser

    ap = build_parser()
    args = ap.parse_args(["reproduce", "seed001", "--seeds", "8", "--duration", "4"])
    assert args.seeds == 8 and args.duration == 4.0 and args.settle == 1.0
    assert ap.parse_args(["reproduce", "seed003"]).seeds == 64
    for bad in (["seed001", "--seeds", "1"], ["seed001", "--duration", "-2"],
                ["seed001", "--dt", "x"], ["seed000", "--duration", "inf"],
                ["seed002", "--dt", "0"], ["seed003", "--seeds", "0"]):
        with pytest.raises(SystemExit) as exc:
            ap.parse_args(["reproduce", *bad])
        assert exc.value.code == 2


def test_number_names_the_option_and_range():
    import argparse
    import re

    from trackjax.cli import number

    assert number("--x")("2.5") == 2.5
    assert number("--n", integer=True, minimum=2, open_lo=False)("2") == 2
    for conv, text, msg in ((number("--x"), "0", "--x = '0'; allowed range: > 0"),
                            (number("--x"), "nan", "allowed range: > 0 (finite)"),
                            (number("--n", integer=True), "1.5", "--n = '1.5' is not an integer"),
                            (number("--s", minimum=0.0, open_lo=False), "-1", ">= 0")):
        with pytest.raises(argparse.ArgumentTypeError, match=re.escape(msg)):
            conv(text)


def test_optimize_subcommand_is_python_m_optimize():
    """`trackjax optimize` and `python -m optimize` share one option set and one runner."""
    import argparse

    from optimize.__main__ import main as optimize_main
    from trackjax.cli import add_optimize_arguments, build_parser, run_optimize

    args = build_parser().parse_args(["optimize", "seed003_dlc", "--tiny", "--out", "x"])
    assert (args.study, args.tiny, args.fresh, args.out) == ("seed003_dlc", True, False, "x")
    assert args.func is run_optimize
    ap = argparse.ArgumentParser()
    add_optimize_arguments(ap)
    same = {k: v for k, v in vars(args).items() if k != "command"}
    assert vars(ap.parse_args(["seed003_dlc", "--tiny", "--out", "x"])) == same
    assert build_parser().parse_args(["optimize"]).study == "default"
    with pytest.raises(SystemExit) as exc:
        optimize_main(["--no-such-option"])
    assert exc.value.code == 2
