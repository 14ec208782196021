"""trackjax.histories and `trackjax simulate ... --save`: round trips, units, seed selection."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from trackjax.cli import main
from trackjax.histories import (
    OUTPUT_UNITS,
    History,
    check_outputs,
    parse_outputs,
    parse_seeds,
    read_history_csv,
    read_metrics_csv,
    write_history,
)

SIZE = ["--seeds", "3", "--duration", "2", "--settle", "0.5", "--no-figure", "--quiet"]


def _direct(seed_index, n_seeds=3, save_every=1, duration=2.0, dt=1e-3):
    """Seed ``seed_index`` of the quarter-car Monte Carlo, simulated directly (same key)."""
    from trackjax.road import quarter_car_road
    from trackjax.simulate import simulate
    from trackjax.vehicles.quarter_car import QuarterCar, quarter_car_preset

    params = quarter_car_preset("seed003_truck", strut="model1")
    key = jax.random.split(jax.random.PRNGKey(0), n_seeds)[seed_index]
    road = quarter_car_road(key, "C", 40 / 3.6, duration, dt,
                            contact_length=float(params.tire_contact_length))
    return params, simulate(QuarterCar(), params, road, dt, save_every=save_every)


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    d = tmp_path_factory.mktemp("hist")
    assert main(["simulate", "quarter-car", *SIZE, "--out", str(d), "--save",
                 str(d / "qc.nc"), "--save-seeds", "0,2"]) == 0
    assert main(["simulate", "quarter-car", *SIZE, "--out", str(d), "--save",
                 str(d / "one.csv"), "--save-seeds", "1", "--save-outputs", "z_b,tire_force",
                 "--save-every", "4"]) == 0
    return d


def test_netcdf_round_trip_equals_a_direct_simulation_of_the_chosen_seed(saved):
    xr = pytest.importorskip("xarray")
    ds = xr.open_dataset(saved / "qc.nc", engine="scipy")
    assert ds["seed"].values.tolist() == [0, 2]
    assert ds["time"].attrs["units"] == "s"
    _, sol = _direct(2)
    np.testing.assert_allclose(ds["time"].values, np.asarray(sol.ts), rtol=0, atol=1e-12)
    assert set(ds.data_vars) == set(sol.out)  # default: every output
    for name, ref in sol.out.items():
        assert ds[name].dims == ("seed", "time")
        assert ds[name].attrs["units"] == OUTPUT_UNITS["quarter_car"][name][0]
        assert ds[name].attrs["long_name"]
        np.testing.assert_allclose(ds[name].sel(seed=2).values, np.asarray(ref),
                                   rtol=1e-9, atol=1e-12 * float(np.max(np.abs(ref)) + 1))
    assert float(ds.attrs["dt_s"]) == 1e-3
    assert ds.attrs["preset"] == "seed003_truck" and "simulate" in ds.attrs["command"]
    assert "jax" in ds.attrs["provenance"] and "git_commit" in ds.attrs
    ds.close()


def test_saved_history_reproduces_the_monte_carlo_metrics_of_its_seed(saved):
    """The saved run is exactly seed i's Monte Carlo run: its metrics equal the table's."""
    xr = pytest.importorskip("xarray")
    from trackjax.metrics.vehicles import quarter_car_metrics

    ds = xr.open_dataset(saved / "qc.nc", engine="scipy")
    _, cols, units = read_metrics_csv(saved / "qc_metrics.csv")
    assert cols["seed"].tolist() == [0, 1, 2]  # every seed of the Monte Carlo
    assert units["dlc"] == "-" and units["absorbed_power"] == "W"
    params, _ = _direct(0)
    for s in (0, 2):
        out = {k: jnp.asarray(ds[k].sel(seed=s).values)
               for k in ("tire_force", "body_acc", "stroke", "stroke_dyn")}
        m = quarter_car_metrics(params, out, 1e-3, 0.5)
        for k in ("dlc", "body_acc_rms", "stroke_rms", "tire_force_min"):
            np.testing.assert_allclose(float(m[k]), cols[k][s], rtol=1e-8)
    ds.close()


def test_csv_round_trip_one_seed_outputs_and_decimation(saved):
    attrs, cols, units = read_history_csv(saved / "one.csv")
    assert list(cols) == ["time", "z_b", "tire_force"]
    assert units == {"time": "s", "z_b": "m", "tire_force": "N"}
    assert attrs["seed"] == "1" and attrs["save_every"] == "4" and attrs["model"] == "quarter_car"
    _, sol = _direct(1, save_every=4)
    np.testing.assert_allclose(cols["time"], np.asarray(sol.ts), atol=1e-12)
    for k in ("z_b", "tire_force"):
        np.testing.assert_allclose(cols[k], np.asarray(sol.out[k]), rtol=1e-9,
                                   atol=1e-12 * float(np.max(np.abs(sol.out[k]))))
    assert (saved / "one_metrics.csv").is_file()


def test_choices_are_checked_with_the_field_named():
    assert parse_seeds("0, 3", 4) == (0, 3)
    assert parse_outputs("all") is None and parse_outputs("z_b,road") == ("z_b", "road")
    for text, msg in (("4", r"\[0, 3\]"), ("x", "not an integer"), ("1,1", "repeated"),
                      ("", "not an integer")):
        with pytest.raises(ValueError, match=msg) as exc:
            parse_seeds(text, 4, "--save-seeds")
        assert "--save-seeds" in str(exc.value)
    with pytest.raises(ValueError, match="--save-outputs.*nope.*allowed: z_b, road"):
        check_outputs(("z_b", "nope"), ("z_b", "road"), "--save-outputs")


def test_writer_refuses_several_seeds_in_csv_and_unknown_suffixes(tmp_path):
    h = History("quarter_car", (0, 1), np.arange(3.0), {"z_b": np.zeros((2, 3))})
    with pytest.raises(ValueError, match="one seed for .csv"):
        write_history(tmp_path / "x.csv", h)
    with pytest.raises(ValueError, match=r"allowed: \.nc, \.csv"):
        write_history(tmp_path / "x.txt", h)
    one = History("quarter_car", (5,), np.arange(3.0) * 0.1, {"z_b": np.ones((1, 3))})
    _, cols, units = read_history_csv(write_history(tmp_path / "y.csv", one))
    assert units["z_b"] == "m" and cols["z_b"].tolist() == [1.0, 1.0, 1.0]


def test_every_model_output_has_a_unit():
    """The units table covers every output each vehicle model returns (traced, not run)."""
    from trackjax.road import RoadInput
    from trackjax.vehicles.inplane import InplaneModel, inplane_preset
    from trackjax.vehicles.platform import PlatformModel, platform_preset
    from trackjax.vehicles.quarter_car import QuarterCar, quarter_car_preset

    cases = {"quarter_car": (QuarterCar(), quarter_car_preset("seed003_truck"), (3,)),
             "inplane": (InplaneModel(), inplane_preset("han2017_vehicle"), (3, 6)),
             "platform": (PlatformModel(), platform_preset("basic"), (3, 2, 7))}
    for kind, (model, params, shape) in cases.items():
        flat = jnp.zeros(shape)
        u = RoadInput(q=flat, qdot=flat)

        def outs(p, model=model, u=u):
            y0 = model.initial_state(p, u)
            return model.outputs(model.prepare(p), y0, jax.tree_util.tree_map(lambda a: a[0], u))

        with jax.numpy_rank_promotion("allow"):  # platform's (N,) x (2, N) broadcasts
            names = jax.eval_shape(outs, params)
        missing = set(names) - set(OUTPUT_UNITS[kind])
        assert not missing, (kind, missing)
        for name, leaf in names.items():  # the declared extra dims match the shapes
            assert len(leaf.shape) == len(OUTPUT_UNITS[kind][name][2]), (kind, name)
