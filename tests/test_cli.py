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
