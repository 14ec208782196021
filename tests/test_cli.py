"""The `trackjax` command: main job on reduced size, and bad input at the boundary."""

import json

import numpy as np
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
    # "command" and the global --no-cache belong to the trackjax parser itself
    same = {k: v for k, v in vars(args).items() if k not in ("command", "no_cache")}
    assert args.no_cache is False
    assert vars(ap.parse_args(["seed003_dlc", "--tiny", "--out", "x"])) == same
    assert build_parser().parse_args(["optimize"]).study == "default"
    with pytest.raises(SystemExit) as exc:
        optimize_main(["--no-such-option"])
    assert exc.value.code == 2


# ----------------------------------------------------------------------------- issue 16
QC = ["simulate", "quarter-car", "--seeds", "2", "--duration", "1", "--settle", "0.2",
      "--no-figure", "--quiet"]


def _user_error(argv, capsys, field, runner=main):
    """argv ends in exit status 2 with ``field`` in the message and no traceback."""
    assert runner(argv) == 2
    err = capsys.readouterr().err
    assert field in err, err
    assert "Traceback" not in err and "error:" in err
    return err


@pytest.mark.parametrize("argv,field", [
    (["simulate", "quarter-car", "--preset", "han2017_unit"], "--preset"),
    (["simulate", "tracked", "--preset", "seed003_truck"], "--preset"),
    (["simulate", "platform", "--preset", "han2017_vehicle"], "--preset"),
    (QC + ["--road", "measured"], "--profile"),
    (QC + ["--road", "measured", "--profile", "no_such_road"], "--profile"),
    (QC + ["--save", "out.txt"], "--save"),
    (QC + ["--save", "x.csv", "--save-seeds", "0,1"], "--save-seeds"),
    (QC + ["--save", "x.nc", "--save-seeds", "5"], "--save-seeds"),
    (QC + ["--save", "x.nc", "--save-outputs", "z_b,nope"], "--save-outputs"),
    (QC + ["--save", "x.nc", "--save-every", "7"], "--save-every"),
    (QC + ["--road", "obstacle", "--obstacle-at", "3"], "--obstacle-at"),
    (QC + ["--settle", "2"], "--settle"),
    (["calibrate", "nope.csv", "--preset", "seed003_truck"], "--preset"),
    (["calibrate", "drop.lvm", "--export", "unit.toml"], "--export"),
    (["calibrate", "a.csv", "b.lvm"], "DATA"),
    (["calibrate", "nope.csv", "--fit-area", "--preset", "han2017_unit"], "--fit-area"),
])
def test_user_errors_exit_2_naming_the_field(argv, field, capsys, tmp_path):
    _user_error([*argv, "--out", str(tmp_path)] if argv[0] == "simulate" else argv, capsys,
                field)


def test_unstable_dt_is_refused_with_the_limit(capsys, tmp_path):
    err = _user_error(QC + ["--dt", "0.5", "--duration", "2", "--out", str(tmp_path)],
                      capsys, "dt = 0.5")
    assert "stability limit" in err and "allowed" in err


def test_bad_measured_profile_file_names_the_column(tmp_path, capsys):
    bad = tmp_path / "road.txt"
    bad.write_text("0 0\n1 x\n2 0\n")
    _user_error(QC + ["--road", "measured", "--profile", str(bad), "--out", str(tmp_path)],
                capsys, "elevation")


def test_measured_road_skips_cleanly_without_the_shared_data(tmp_path, capsys):
    rc = main(QC + ["--road", "measured", "--profile", "sorel", "--data", str(tmp_path),
                    "--out", str(tmp_path)])
    assert rc == 0
    err = capsys.readouterr().err
    assert "skipped" in err and str(tmp_path / "road_profiles") in err


def test_measured_road_from_a_profile_file(tmp_path, capsys):
    x = np.arange(0.0, 40.0, 0.1)
    (tmp_path / "road.csv").write_text("u_m,z_m\n" + "\n".join(
        f"{a},{0.01 * np.sin(2 * np.pi * a / 3.0) + 0.002 * a}" for a in x) + "\n")
    assert main(QC + ["--road", "measured", "--profile", str(tmp_path / "road.csv"),
                      "--duration", "1.5", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "measured profile" in out and "dlc" in out
    js = json.loads((tmp_path / "quarter_car_metrics.json").read_text())
    assert len(js["per_seed"]["dlc"]) == 2 and js["provenance"]["versions"]["jax"]
    assert js["per_seed"]["dlc"][0] != js["per_seed"]["dlc"][1]  # two different segments


def _study(tmp_path, text):
    p = tmp_path / "s.toml"
    p.write_text(text)
    return str(p)


def test_optimize_errors_exit_2_with_the_study_named(tmp_path, capsys):
    from optimize.__main__ import main as optimize_main

    err = _user_error(["no_such_study"], capsys, "no_such_study", optimize_main)
    assert "default" in err and "seed003_dlc" in err  # the allowed names
    _user_error(["optimize", "no_such_study"], capsys, "no_such_study")
    no_vars = ('name = "x"\nkind = "optimise"\nmodel = "quarter_car"\n[sim]\nn_seeds = 2\n'
               '[[conditions]]\nroad_class = "C"\nspeed_kmh = 40\n[objective]\n'
               'terms = {dlc = 1.0}\n')
    _user_error([_study(tmp_path, no_vars)], capsys, "variables", optimize_main)
    _user_error([_study(tmp_path, 'name = "x"\nkind = [oops\n')], capsys, "TOML",
                optimize_main)
    _user_error([_study(tmp_path, 'name = "x"\nkind = "fast"\nmodel = "quarter_car"\n')],
                capsys, "kind", optimize_main)


def test_optimize_list_shows_the_studies_with_titles(capsys):
    from optimize.__main__ import main as optimize_main
    from optimize.study import STUDY_DIR, list_studies

    assert main(["optimize", "--list"]) == 0
    out = capsys.readouterr().out
    studies = list_studies()
    assert set(studies) == {p.stem for p in STUDY_DIR.glob("*.toml")}
    for name, title in studies.items():
        assert name in out and title and title in out
    assert optimize_main(["--list"]) == 0
    assert capsys.readouterr().out == out


def test_version(capsys):
    from importlib import metadata

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"trackjax {metadata.version('trackjax')}"


def _parsers(ap, path=("trackjax",)):
    import argparse

    yield path, ap
    for action in ap._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                yield from _parsers(sub, (*path, name))


def test_every_option_has_help_with_its_default_and_every_command_an_example():
    import argparse

    from trackjax.cli import build_parser

    for path, p in _parsers(build_parser()):
        fmt = p._get_formatter()
        assert "``" not in (p.description or ""), path  # plain text, no RST
        assert "example" in (p.epilog or ""), path
        for a in p._actions:
            if isinstance(a, argparse._HelpAction | argparse._VersionAction
                          | argparse._SubParsersAction):
                continue
            assert a.help, (path, a.dest)
            text = fmt._get_help_string(a) % vars(a) if "%" in fmt._get_help_string(a) \
                else fmt._get_help_string(a)
            if a.default is not None and a.default is not False:
                assert "default" in text, (path, a.dest, text)
            if a.type is not None and a.option_strings:  # a number: its unit
                assert "[" in text, (path, a.dest, text)


def test_bench_needs_the_source_tree(monkeypatch, tmp_path, capsys):
    import trackjax.cli.commands as cli

    monkeypatch.setattr(cli, "BENCH_HARNESS", tmp_path / "benchmarks" / "harness.py")
    _user_error(["bench", "--quick"], capsys, "source tree")


def test_bench_runs_the_harness_with_its_options(monkeypatch):
    import trackjax.cli.commands as cli

    calls = []
    monkeypatch.setattr(cli.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    assert cli.BENCH_HARNESS.is_file()  # the tests run from the source checkout
    assert main(["bench", "tracked", "--quick", "--sizes", "1,2"]) == 0
    assert calls[-1][1:] == [str(cli.BENCH_HARNESS), "--workload", "tracked", "--quick",
                             "--sizes", "1,2"]
    assert main(["bench"]) == 0 and calls[-1][-1] == "quarter_car"
    with pytest.raises(SystemExit):
        main(["simulate", "quarter-car", "--no-such-option"])  # others stay strict


def test_quiet_silences_progress(tmp_path, capsys):
    assert main(QC + ["--road", "obstacle", "--out", str(tmp_path)]) == 0
    assert capsys.readouterr().err == ""
    assert main([a for a in QC if a != "--quiet"] + ["--road", "obstacle", "--out",
                                                      str(tmp_path)]) == 0
    assert "simulating 1 run" in capsys.readouterr().err


@pytest.fixture
def allow_rank_promotion():
    import jax

    old = jax.config.jax_numpy_rank_promotion
    jax.config.update("jax_numpy_rank_promotion", "allow")  # as tests/test_platform.py
    yield
    jax.config.update("jax_numpy_rank_promotion", old)


def test_simulate_tracked_and_platform_tiny(tmp_path, capsys, allow_rank_promotion):
    xr = pytest.importorskip("xarray")
    assert main(["simulate", "tracked", "--seeds", "2", "--duration", "0.5", "--settle", "0.1",
                 "--quiet", "--out", str(tmp_path), "--save", str(tmp_path / "t.nc"),
                 "--save-outputs", "gap,tension", "--save-every", "5"]) == 0
    out = capsys.readouterr().out
    for metric in ("D_rms", "F_ratio", "W_rms", "driver_wk_rms"):
        assert metric in out
    ds = xr.open_dataset(tmp_path / "t.nc", engine="scipy")
    assert ds["gap"].dims == ("seed", "time", "wheel") and ds["gap"].shape == (1, 101, 6)
    assert ds["tension"].attrs["units"] == "N" and ds["station"].attrs["units"] == "m"
    ds.close()
    assert main(["simulate", "platform", "--duration", "1", "--settle", "0.1", "--dt", "2e-3",
                 "--quiet", "--out", str(tmp_path), "--save", str(tmp_path / "p.nc"),
                 "--save-outputs", "travel,road,roll_rate"]) == 0
    out = capsys.readouterr().out
    assert "roll_rate_peak" in out and "under the right track" in out
    ds = xr.open_dataset(tmp_path / "p.nc", engine="scipy")
    assert ds["travel"].dims == ("seed", "time", "side", "wheel")
    road = ds["road"].values[0]  # (time, side, wheel): the obstacle under the right track
    assert np.all(road[:, 0] == 0.0) and 0.05 < road[:, 1, 0].max() <= 0.071 + 1e-9
    ds.close()
