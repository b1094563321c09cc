"""xarray results: labelled Datasets, NetCDF4 files, and the round trip back."""

from __future__ import annotations

import json

import numpy as np
import pytest

import scalesync as ss

xr = pytest.importorskip("xarray")
pytest.importorskip("h5netcdf")


@pytest.fixture(scope="module")
def sim():
    return ss.simulate(
        ss.example(2).design(), ss.networks.paper_network(2), t_final=10.0, seed=2, progress=False
    )


def test_dataset_has_the_dimensions_and_provenance(sim):
    ds = sim.to_xarray()
    T, N, n = sim.x.shape
    assert ds["x"].dims == ("time", "agent", "state") and ds["x"].shape == (T, N, n)
    assert ds["u"].dims == ("time", "agent", "input") and ds.sizes["input"] == 3
    assert ds["controller"].dims == ("time", "agent", "controller_state")
    assert list(ds["controller_state"].values[:2]) == ["x_hat[0]", "x_hat[1]"]
    assert ds["root"].values.tolist() == [True] + [False] * 9
    np.testing.assert_array_equal(ds["sync_error"].values, sim.sync_error())
    # a labelled selection is the same as the array's
    np.testing.assert_array_equal(ds["x"].sel(agent=3, state=0).values, sim.x[:, 3, 0])
    assert json.loads(ds.attrs["settings"]) == sim.settings
    assert json.loads(ds.attrs["design"])["protocol"] == 6
    assert json.loads(ds.attrs["network"])["n_agents"] == 10
    assert {"scalesync", "numpy", "xarray"} <= set(json.loads(ds.attrs["versions"]))


def test_netcdf_round_trip(sim, tmp_path):
    path = sim.to_netcdf(tmp_path / "run.nc")
    with xr.open_dataset(path, engine="h5netcdf") as ds:
        xr.testing.assert_identical(ds.load(), sim.to_xarray())
    back = ss.Simulation.load_netcdf(path)
    for name in ("t", "x", "xr", "controller", "u", "sat_u"):
        np.testing.assert_array_equal(getattr(back, name), getattr(sim, name))
    assert back.status == sim.status and back.settings == sim.settings
    np.testing.assert_array_equal(back.design.feedback, sim.design.feedback)
    assert (back.network.adjacency != sim.network.adjacency).nnz == 0
    assert back.network.roots == sim.network.roots
    assert ss.Simulation.from_xarray(sim.to_xarray()).stats == sim.stats


def test_batch_dataset_has_a_run_dimension(tmp_path):
    d = ss.design(ss.example(1).agent)
    nets = [ss.networks.random_tree(k, seed=k) for k in (4, 6)]
    batch = ss.simulate_batch(d, nets, t_final=20.0, seed=1)
    ds = batch.to_xarray()
    assert ds["sync_error"].dims == ("run", "time") and ds.sizes["run"] == 2
    assert ds["n_agents"].values.tolist() == [4, 6]
    assert np.isnan(ds["x0"].values[0, 4:]).all()  # padding past the smaller network
    np.testing.assert_array_equal(ds["x_final"].values[1], batch.x_final[1])
    ds.to_netcdf(tmp_path / "batch.nc", engine="h5netcdf")
    with xr.open_dataset(tmp_path / "batch.nc", engine="h5netcdf") as back:
        xr.testing.assert_identical(back.load(), ds)


def test_a_foreign_dataset_is_refused():
    with pytest.raises(ss.ScalesyncError, match=r"not a scalesync simulation.*to_xarray"):
        ss.Simulation.from_xarray(xr.Dataset())
