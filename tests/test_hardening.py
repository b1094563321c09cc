"""Bad input meets one clear error before any work; nothing computed is lost; files and
logs behave like a Unix tool's."""

from __future__ import annotations

import os
import stat
import textwrap
from pathlib import Path

import numpy as np
import pytest

import scalesync as ss
from conftest import TINY_CAMPAIGN as CAMPAIGN
from scalesync._campaign import _sweep, open_campaign, sweep
from scalesync._campaign._run import run_task
from scalesync._campaign._spec import parse_campaign
from scalesync._cli import main
from scalesync._progress import progress_bar
from scalesync._scenario import ScenarioError, load_scenario

SCENARIO = """
    [agent]
    example = 1
    [network]
    generator = "paper"
    number = 1
    [simulation]
    t_final = 20.0
    seed = 7
"""


def _write(folder: Path, text: str, name: str) -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture
def no_work(monkeypatch):
    """Make any integration fail loudly: errors must come before the work."""

    def forbidden(*args, **kwargs):
        raise AssertionError("the simulation started although the input was bad")

    for engine in (ss.engines.NumbaEngine, ss.engines.ScipyEngine, ss.engines.JaxEngine):
        monkeypatch.setattr(engine, "run", forbidden)


@pytest.fixture(scope="module")
def d():
    return ss.design(ss.example(1).agent)


NET = ss.networks.paper_network(1)


@pytest.mark.parametrize(
    ("t_eval", "match"),
    [
        ([3.0, 1.0, 2.0], r"strictly increasing; t_eval\[1\] = 1 follows t_eval\[0\] = 3"),
        ([1.0, 1.0], "strictly increasing"),
        ([-1.0, 2.0], r"must lie in \[0, t_final\] = \[0, 10\]; got times from -1 to 2"),
        ([0.0, 30.0], r"must lie in \[0, t_final\].*raise `t_final`"),
        ([0.0, np.nan], "NaN or infinite"),
        ([[0.0, 1.0]], "non-empty 1-D"),
        ([], "non-empty 1-D"),
        ("soon", "must be an array of times"),
    ],
)
def test_bad_t_eval_is_refused_by_every_entry_point(d, no_work, t_eval, match):
    for engine in ("numba", "scipy"):
        with pytest.raises(ValueError, match=match):
            ss.simulate(d, NET, t_final=10.0, seed=0, t_eval=t_eval, engine=engine)
    with pytest.raises(ValueError, match=match):
        ss.simulate_batch(d, [NET], t_final=10.0, seed=0, t_eval=t_eval)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"until": 2.0}, ValueError, r"`until` is a relative .* must lie in \(0, 1\)"),
        ({"until": 1.0}, ValueError, r"`until` .*\(0, 1\)"),
        ({"rtol": 1.5}, ValueError, r"`rtol` must lie in \[2\.2e-14, 1\)"),
        ({"rtol": 1e-20}, ValueError, r"at least 100 machine epsilons"),
        ({"max_points": 0}, ValueError, "`max_points` must be an integer >= 2"),
        ({"max_points": 2.5}, ValueError, "`max_points` must be an integer >= 2"),
        ({"ic_size": (5.0, 1.0)}, ValueError, r"`ic_size` must be \(lo, hi\) with 0 <= lo"),
        ({"ic_size": (1.0,)}, ValueError, r"`ic_size` must be two numbers"),
        ({"ic_size": (1.0, 1e200)}, ValueError, "overflows float64"),
        ({"seed": -1}, TypeError, "`seed` must be a non-negative int"),
        ({"seed": np.random.default_rng(0)}, TypeError, "a Generator cannot be recorded"),
        ({"progress": "yes"}, TypeError, "`progress` must be True or False"),
        ({"x0": np.full((3, 2), 1e200)}, ValueError, r"`x0` has an entry of size 1e\+200"),
        ({"x0": np.full((3, 2), 1e308)}, ValueError, "overflows float64"),
        ({"max_steps": np.int64(0)}, ValueError, "`max_steps` must be a positive integer"),
    ],
)
def test_bad_simulation_options_before_any_work(d, no_work, kwargs, error, match):
    args = {"t_final": 10.0, "seed": 0, "progress": False} | kwargs
    with pytest.raises(error, match=match):
        ss.simulate(d, NET, **args)


def test_max_steps_given_as_numpy_int_is_recorded_as_int(d, tmp_path):
    sim = ss.simulate(d, NET, t_final=5.0, seed=0, max_steps=np.int64(10_000), progress=False)
    assert type(sim.settings["max_steps"]) is int
    sim.save(tmp_path / "run.h5")  # the settings are JSON


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"until": 1.0}, r"`until` .*\(0, 1\)"),
        ({"seed": np.int64(3), "ic_size": (3.0, 1.0)}, "`ic_size` must be"),
        ({"initial": [(np.full((3, 2), np.nan), np.zeros(2), np.zeros((3, 4)))], "seed": None},
         r"`initial\[0\]`: x0 has NaN"),
        ({"max_points": 1}, "`max_points` must be an integer >= 2"),
    ],
)  # fmt: skip
def test_bad_batch_options(d, kwargs, match):
    args = {"t_final": 10.0, "seed": 0} | kwargs
    with pytest.raises((ValueError, TypeError), match=match):
        ss.simulate_batch(d, [NET], **args)


def test_settling_time_levels(d):
    sim = ss.simulate(d, NET, t_final=5.0, seed=0, progress=False)
    for bad in (2.0, 0.0, float("nan")):
        with pytest.raises(ValueError, match="`tol`"):
            sim.settling_time(bad)
    batch = ss.simulate_batch(d, [NET], t_final=5.0, seed=0)
    with pytest.raises(ValueError, match=r"`tol` is a relative"):
        batch.settling_times(1.5)


def test_a_run_that_cannot_fit_in_memory_is_refused_with_the_estimate(d, no_work, tmp_path):
    with pytest.raises(ss.MemoryLimitError, match=r"1000000000 agents .* needs about .*GiB"):
        ss.networks.random_tree(10**9, seed=0)
    big = ss.networks.random_tree(100_000, seed=0)
    with pytest.raises(ss.MemoryLimitError, match=r"simulating 100000 agents needs about"):
        ss.simulate(d, big, t_final=1.0, seed=0, t_eval=np.linspace(0.0, 1.0, 10**6))
    # in a scenario file: the file, the line and the key
    text = SCENARIO.replace(
        'generator = "paper"\n    number = 1', 'generator = "path"\n    n_agents = 1000000000'
    )
    path = _write(tmp_path, text, "big.toml")
    with pytest.raises(ScenarioError, match=r"big\.toml:\d+: \[network\].*needs about"):
        load_scenario(path)


def test_a_campaign_run_too_large_is_stored_as_error_without_costing_a_worker(tmp_path, capsys):
    spec = parse_campaign(CAMPAIGN.replace("sizes = [4]", "sizes = [4, 1000000000]"), "c.toml")
    big = next(t for t in spec.tasks() if t.n_agents == 10**9)
    record = run_task(big)
    assert record["status"] == "error" and "MemoryLimitError" in record["message"]
    assert "needs about" in record["message"]
    path = _write(tmp_path, CAMPAIGN.replace("sizes = [4]", "sizes = [1000000000]"), "c.toml")
    code = main(["sweep", str(path), "--out", str(tmp_path / "out"), "--quiet", "--workers", "1"])
    captured = capsys.readouterr()
    assert code == 1  # every run errored: not a success
    assert "1 of 1 runs ended in error" in captured.err and "needs about" in captured.err
    assert open_campaign(tmp_path / "out").counts == {"error": 1}


@pytest.mark.parametrize("value", ["-1", "0", "two"])
@pytest.mark.parametrize("option", ["--workers", "--max-worker-deaths"])
def test_sweep_worker_counts_must_be_positive(tmp_path, capsys, option, value):
    with pytest.raises(SystemExit) as exc:
        main(["sweep", "example1", "--out", str(tmp_path), option, value])
    assert exc.value.code == 2
    assert "must be a positive integer" in capsys.readouterr().err
    with pytest.raises(ValueError, match="`n_workers` must be a positive integer"):
        sweep("example1", out=tmp_path, n_workers=0)


def _one_line_error(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert err.startswith("scalesync: error:") and "\n" not in err, err
    return err


@pytest.mark.parametrize("command", ["example", "simulate", "sweep", "report"])
def test_an_output_folder_that_is_a_file_is_refused_before_the_work(
    tmp_path, capsys, no_work, monkeypatch, command
):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    scenario = _write(tmp_path, SCENARIO, "s.toml")
    campaign = _write(tmp_path, CAMPAIGN, "c.toml")
    if command == "report":  # a real store to report on, into a folder that is a file
        assert main(["sweep", str(campaign), "--out", str(tmp_path / "res"), "--quiet"]) == 0
        capsys.readouterr()
    monkeypatch.setattr(_sweep, "_execute", lambda *a, **k: pytest.fail("the sweep started"))
    argv = {
        "example": ["example", "1", "--out", str(blocker)],
        "simulate": ["simulate", str(scenario), "--out", str(blocker)],
        "sweep": ["sweep", str(campaign), "--out", str(blocker)],
        "report": ["report", str(tmp_path / "res"), "--out", str(blocker)],
    }[command]
    assert main([*argv, "--quiet"] if command != "report" else argv) == 2
    assert "is a file, not a folder" in _one_line_error(capsys)


def test_a_write_that_fails_at_the_end_keeps_the_run(tmp_path, capsys, monkeypatch):
    scenario = _write(tmp_path, SCENARIO, "s.toml")

    def full_disk(self, *args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(ss.Simulation, "to_csv", full_disk)
    assert main(["simulate", str(scenario), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = _one_line_error(capsys)
    assert "No space left on device" in err and "the run is kept in" in err
    kept = Path(err.split("the run is kept in ")[1].strip())
    try:
        assert ss.Simulation.load(kept).network.n_agents == 3
    finally:
        kept.unlink()


def test_reading_a_folder_never_creates_a_store(tmp_path, capsys):
    empty = tmp_path / "nothing"
    empty.mkdir()
    assert main(["report", str(empty)]) == 2
    assert "holds no campaign store" in _one_line_error(capsys)
    assert list(empty.iterdir()) == []
    assert main(["report", str(tmp_path / "missing")]) == 2
    assert not (tmp_path / "missing").exists()


def test_a_store_belongs_to_one_campaign(tmp_path, capsys):
    first = _write(tmp_path, CAMPAIGN, "a.toml")
    second = _write(tmp_path, CAMPAIGN.replace('name = "tiny"', 'name = "other"'), "b.toml")
    out = tmp_path / "out"
    assert main(["sweep", str(first), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert main(["sweep", str(second), "--out", str(out), "--quiet"]) == 2
    err = _one_line_error(capsys)
    assert "holds the store of campaign 'tiny' (1 runs)" in err and "another --out" in err
    assert open_campaign(out).spec.name == "tiny"  # untouched
    assert main(["sweep", str(first), "--out", str(out), "--quiet"]) == 0  # resuming is fine


def test_ctrl_c_and_a_closed_pipe_end_in_one_line_and_conventional_codes(
    tmp_path, capsys, monkeypatch
):
    from scalesync import _cli

    def interrupted(args):
        raise KeyboardInterrupt

    def closed(args):
        raise BrokenPipeError

    campaign = _write(tmp_path, CAMPAIGN, "c.toml")
    monkeypatch.setattr(_cli, "_cmd_sweep", interrupted)
    assert main(["sweep", str(campaign), "--out", str(tmp_path / "o")]) == 130
    err = capsys.readouterr().err.strip()
    assert err == (
        "scalesync: interrupted; every finished run is in the store; rerun the same "
        "command to resume"
    )
    monkeypatch.setattr(_cli, "_cmd_example", closed)
    assert main(["example", "1"]) == 141
    assert capsys.readouterr().err == ""  # a closed pipe is not an error to report


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(_sweep, "SCHEDULER_TIMEOUT", 1.0)
    campaign = _write(tmp_path, CAMPAIGN, "c.toml")
    code = main(
        ["sweep", str(campaign), "--out", str(tmp_path / "o"), "--quiet",
         "--scheduler", "tcp://127.0.0.1:9"]
    )  # fmt: skip
    assert code == 2
    assert "cannot reach the Dask scheduler at tcp://127.0.0.1:9 within 1 s" in (
        _one_line_error(capsys)
    )


@pytest.mark.parametrize("umask", [0o022, 0o027])
def test_files_get_the_permissions_the_umask_gives(d, tmp_path, umask):
    from scalesync.plotting import save_figures

    old = os.umask(umask)
    try:
        sim = ss.simulate(d, NET, t_final=5.0, seed=0, progress=False)
        paths = [sim.save(tmp_path / "r.h5"), sim.to_csv(tmp_path / "r.csv")]
        paths += save_figures(sim, tmp_path)
        paths.append(d.controller().save(tmp_path / "c.json"))
    finally:
        os.umask(old)
    for p in paths:
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask, p


def test_progress_bars_stay_off_when_nobody_watches(capsys):
    bar = progress_bar(total=10, desc="sweep", unit="run", enabled=True)
    bar.update(10)
    bar.close()
    assert bar.disable  # standard error is not a terminal under pytest
    assert capsys.readouterr().err == ""
    assert progress_bar(total=1, desc="x", unit="u", enabled=False).disable


def test_large_csv_is_announced_and_can_be_thinned(tmp_path, capsys, monkeypatch):
    from scalesync import _cli

    scenario = _write(tmp_path, SCENARIO, "s.toml")
    monkeypatch.setattr(_cli, "_CSV_NOTICE_BYTES", 0)
    out = tmp_path / "out"
    assert main(["simulate", str(scenario), "--out", str(out), "--quiet", "--csv-every", "5"]) == 0
    err = capsys.readouterr().err
    assert "writing simulation.csv: about" in err and "--csv-every K" in err
    sim = ss.Simulation.load(out / "simulation.h5")
    rows = (out / "simulation.csv").read_text().splitlines()
    assert len(rows) - 1 == len(range(0, sim.t.size, 5)) + ((sim.t.size - 1) % 5 != 0)
    assert (
        rows[-1].split(",")[0] == repr(float(sim.t[-1]))
        or float(rows[-1].split(",")[0]) == sim.t[-1]
    )
    assert (
        main(["simulate", str(scenario), "--out", str(tmp_path / "o2"), "--quiet", "--no-csv"])
        == 0
    )
    assert not (tmp_path / "o2" / "simulation.csv").exists()
    two = sim.to_csv(tmp_path / "two.csv", agents=[0, 2])
    header = two.read_text().splitlines()[0].split(",")
    assert "x_1_0" not in header and "x_2_0" in header
    with pytest.raises(ValueError, match=r"`agents` must be indices in 0\.\.2"):
        sim.to_csv(tmp_path / "bad.csv", agents=[5])
    with pytest.raises(ValueError, match="`every` must be a positive integer"):
        sim.to_csv(tmp_path / "bad.csv", every=0)


def test_tune_checks_its_options_before_designing():
    agent = ss.example(1).agent
    for kwargs, match in [
        ({"tol": 1.5}, r"`tol` is a relative"),
        ({"magnitudes": []}, "`magnitudes` is empty"),
        ({"magnitudes": [-1.0]}, "`magnitudes` must be a finite number > 0"),
        ({"evaluations": 0}, "`evaluations` must be a positive integer"),
        ({"t_cap": 0.0}, "`t_cap` must be a finite number > 0"),
        ({"training": []}, "`training` is empty"),
    ]:
        with pytest.raises(ValueError, match=match):
            ss.tune(agent, **kwargs)


def test_network_inputs_that_overflow_or_are_not_integers():
    with pytest.raises(ss.NetworkError, match=r"edge weight of 1e\+200 is beyond 1e\+150"):
        ss.Network.from_edges(3, [(0, 1, 1.0), (1, 2, 1e200)], roots=[0])
    with pytest.raises(ValueError, match="`edges` must be numbers"):
        ss.Network.from_edges(3, [("0", "1")], roots=[0])
    with pytest.raises(TypeError, match=r"`roots` must be a sequence of agents"):
        ss.Network.from_edges(3, [(0, 1), (1, 2)], roots=0)
    with pytest.raises((TypeError, ValueError), match="roots"):
        ss.Network.from_edges(3, [(0, 1), (1, 2)], roots=[0.5])
    with pytest.raises(TypeError, match="`extra_edges` must be an integer"):
        ss.networks.random_tree(5, extra_edges=1.5, seed=0)
    with pytest.raises(TypeError, match=r"`tolerances` must be a scalesync\.Tolerances"):
        ss.classify([[0.0]], [[1.0]], tolerances=1e-9)


def test_a_corrupt_or_foreign_store_is_refused_and_left_as_it_was(tmp_path, capsys):
    import sqlite3

    garbage = tmp_path / "garbage"
    garbage.mkdir()
    (garbage / "campaign.sqlite").write_bytes(os.urandom(4096))
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    with sqlite3.connect(foreign / "campaign.sqlite") as db:
        db.execute("CREATE TABLE x (a)")
    empty = tmp_path / "empty"
    empty.mkdir()
    (empty / "campaign.sqlite").write_bytes(b"")
    campaign = _write(tmp_path, CAMPAIGN, "c.toml")
    for folder, match in ((garbage, "is not a campaign store"), (foreign, "something else"),
                          (empty, "holds no campaign store")):  # fmt: skip
        before = (folder / "campaign.sqlite").read_bytes()
        assert main(["report", str(folder)]) == 2
        assert match in _one_line_error(capsys)
        assert (folder / "campaign.sqlite").read_bytes() == before  # untouched
    for folder in (garbage, foreign):
        assert main(["sweep", str(campaign), "--out", str(folder), "--quiet"]) == 2
        assert "campaign store" in _one_line_error(capsys)


def test_campaign_sizes_and_workers_within_reason(tmp_path, capsys):
    huge = CAMPAIGN.replace("seeds = 1", "seeds = 1000000000")
    with pytest.raises(ss.ScalesyncError, match=r"defines 1000000000 runs.*at most 1000000"):
        parse_campaign(huge, "c.toml")
    for old, new, match in [
        ("sizes = [4]", "sizes = [4, 4]", r"sizes: lists 4 more than once"),
        ("ic_magnitudes = [1]", "ic_magnitudes = [1e200]", "overflow float64"),
        ('families = ["random_tree"]', 'families = ["random_tree"]\n[families.random_tree]\n'
         "extra_edges_per_agent = -1", r"extra_edges_per_agent: must be a number in \[0, 1000\]"),
        ('families = ["random_tree"]', 'families = ["random_tree", "forest"]\n'
         "[families.forest]\nn_roots = 10", "10 roots exceed the smallest size 4"),
        ('families = ["random_tree"]', 'families = ["star"]\n[families.star]\ndirection = "x"',
         "direction: must be 'out' or 'both'"),
    ]:  # fmt: skip
        text = CAMPAIGN.replace(old, new)
        if "[families." in new:  # the family table goes before [simulation]
            head, table = new.split("\n", 1)
            text = CAMPAIGN.replace(old, head).replace("[simulation]", table + "\n[simulation]")
        with pytest.raises(ss.ScalesyncError, match=match):
            parse_campaign(text, "c.toml")
    campaign = _write(tmp_path, CAMPAIGN, "c.toml")
    assert main(["sweep", str(campaign), "--out", str(tmp_path / "o"), "--workers", "1000"]) == 2
    assert "pass at most" in _one_line_error(capsys)


def test_the_command_line_refuses_empty_paths_and_folders_in_the_way(tmp_path, capsys, no_work):
    scenario = _write(tmp_path, SCENARIO, "s.toml")
    assert main(["simulate", str(scenario), "--out", ""]) == 2
    assert "`--out` is empty" in _one_line_error(capsys)
    out = tmp_path / "out"
    (out / "states.png").mkdir(parents=True)
    assert main(["simulate", str(scenario), "--out", str(out), "--quiet"]) == 2
    assert "states.png is a folder" in _one_line_error(capsys)
    fresh = tmp_path / "a" / "b"
    assert main(["example", "1", "--out", str(fresh), "--until", "5", "--quiet"]) == 2
    assert "`until` is a relative" in _one_line_error(capsys)
    assert not (tmp_path / "a").exists()  # a refused run leaves no folder behind
    model = _write(tmp_path, "[agent]\nexample = 1\n", "m.toml")
    assert main(["design", str(model), "--controller", ""]) == 2
    assert "--controller is empty" in _one_line_error(capsys)


def test_usage_errors_and_multi_line_reasons_are_one_line(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["example", "1", "--agents", "7"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("scalesync: error: argument --agents") and "\n" not in err
    model = _write(tmp_path, "[agent]\nA = [[1.0]]\nB = [[1.0]]\n", "m.toml")
    assert main(["design", str(model)]) == 2
    assert "none of the paper's assumptions" in _one_line_error(capsys)
    binary = tmp_path / "b.toml"
    binary.write_bytes(bytes(range(128, 256)))
    assert main(["design", str(binary)]) == 2
    assert "b.toml is not a text file" in _one_line_error(capsys)


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("[agent]\nexample = 1\nA = [[0.0]]\n", "either `example` or the matrices"),
        ("[agent]\nexample = 1\n[design]\ngains = 'paper'\nK = [[-1.0, -2.0]]\n",
         "takes the paper's gains"),
        ("[agent]\nexample = 1\n[design]\nrho = '2'\n",
         r"`rho` must be a positive number; got '2'"),
    ],
)  # fmt: skip
def test_conflicting_or_mistyped_model_keys(tmp_path, text, match):
    from scalesync._scenario import load_model

    with pytest.raises(ScenarioError, match=match):
        load_model(_write(tmp_path, text, "m.toml"))


def test_text_and_booleans_are_not_numbers(d, no_work):
    for kwargs, match in [
        ({"t_final": "5"}, "`t_final` must be a positive number; got '5'"),
        ({"t_final": True}, "`t_final` must be a positive number; got True"),
        ({"until": "0.5"}, "`until` must be a positive number"),
        ({"saturation": "1"}, "`saturation` must be a number"),
        ({"ic_size": ("1", "2")}, "`ic_size` must be two numbers"),
    ]:
        with pytest.raises(ValueError, match=match):
            ss.simulate(d, NET, seed=0, progress=False, **kwargs)
    with pytest.raises(TypeError, match="`root` must be True or False"):
        d.controller(root="yes")


def test_a_damaged_simulation_file_is_refused_naming_it(d, tmp_path):
    import h5py

    sim = ss.simulate(d, NET, t_final=5.0, seed=0, progress=False)
    good = sim.save(tmp_path / "good.h5")
    (tmp_path / "text.h5").write_text("not hdf5")
    with pytest.raises(ss.ScalesyncError, match=r"text\.h5 is not a readable scalesync"):
        ss.Simulation.load(tmp_path / "text.h5")
    with pytest.raises(FileNotFoundError, match=r"missing\.h5: no such file"):
        ss.Simulation.load(tmp_path / "missing.h5")
    cut = tmp_path / "cut.h5"
    cut.write_bytes(good.read_bytes())
    with h5py.File(cut, "a") as f:
        x = f["trajectories/x"][()]
        del f["trajectories/x"]
        f["trajectories/x"] = x[:, :2]
    with pytest.raises(ss.ScalesyncError, match=r"cut\.h5 is damaged: the arrays do not fit"):
        ss.Simulation.load(cut)
    gone = tmp_path / "gone.h5"
    gone.write_bytes(good.read_bytes())
    with h5py.File(gone, "a") as f:
        del f.attrs["stats"]
    with pytest.raises(ss.ScalesyncError, match=r"gone\.h5 is not a readable.*KeyError"):
        ss.Simulation.load(gone)


def test_design_exports_its_controllers_before_printing(tmp_path):
    import subprocess
    import sys

    model = _write(tmp_path, "[agent]\nexample = 2\n", "m.toml")
    run = subprocess.run(
        f"{sys.executable} -m scalesync design {model} --controller {tmp_path / 'c.json'} "
        "| head -c 1",
        shell=True, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert "Traceback" not in run.stderr
    assert (tmp_path / "c_agent.json").exists() and (tmp_path / "c_root.json").exists()
