"""Keeping results: HDF5 round trip, CSV export, atomic writes."""

import csv
import json

import h5py
import numpy as np
import pytest

import scalesync as ss


@pytest.fixture(scope="module")
def sim():
    return ss.simulate(
        ss.example(2).design(), ss.networks.paper_network(2), t_final=10.0, seed=2, progress=False
    )


def test_hdf5_round_trip(sim, tmp_path):
    path = sim.save(tmp_path / "run.h5")
    back = ss.Simulation.load(path)
    for name in ("t", "x", "xr", "controller", "u", "sat_u"):
        np.testing.assert_array_equal(getattr(back, name), getattr(sim, name))
    assert back.status == sim.status and back.settings == sim.settings
    np.testing.assert_array_equal(back.design.feedback, sim.design.feedback)
    assert back.design.protocol == sim.design.protocol
    assert (back.network.adjacency != sim.network.adjacency).nnz == 0
    assert back.network.roots == sim.network.roots


def test_hdf5_file_is_self_describing(sim, tmp_path):
    path = sim.save(tmp_path / "run.h5")
    with h5py.File(path, "r") as f:
        assert f.attrs["format"] == "scalesync.simulation"
        assert "(T, N, n)" in f["trajectories/x"].attrs["description"]
        assert set(f["design/gains"]) == {"K", "Gamma_x", "P_d", "F"}
        versions = json.loads(f.attrs["versions"])
        assert {"scalesync", "numpy", "scipy", "h5py"} <= set(versions)
        assert json.loads(f.attrs["settings"])["seed"] == "2"


def test_csv_export(sim, tmp_path):
    path = sim.to_csv(tmp_path / "run.csv")
    with open(path) as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    N, n, m = 10, 7, 3
    assert header[:2] == ["t", "sync_error"] and len(header) == 2 + n + N * n + 2 * N * m
    assert len(rows) == sim.t.size + 1
    np.testing.assert_allclose(float(rows[-1][0]), sim.t[-1])
    col = header.index("x_9_6")
    np.testing.assert_allclose(float(rows[-1][col]), sim.x[-1, 9, 6])


def test_interrupted_save_keeps_the_good_file(sim, tmp_path, monkeypatch):
    path = sim.save(tmp_path / "run.h5")
    before = path.read_bytes()

    def broken(self, name, *args, **kwargs):
        raise KeyboardInterrupt("interrupted mid-write")

    monkeypatch.setattr(h5py.Group, "create_dataset", broken)
    with pytest.raises(KeyboardInterrupt):
        sim.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.h5"]


def test_load_rejects_foreign_files(tmp_path):
    path = tmp_path / "other.h5"
    with h5py.File(path, "w") as f:
        f.attrs["format"] = "something else"
    with pytest.raises(ss.ScalesyncError, match="not a scalesync simulation file"):
        ss.Simulation.load(path)
