"""Campaigns: specs, reproducible seeds, the store, faults, resuming, reports."""

import dataclasses
import math
import os
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import campaign_faults
from scalesync._campaign._checks import spec_to_toml
from scalesync._campaign._run import RECORD_FIELDS, run_task
from scalesync._campaign._spec import parse_campaign
from scalesync._campaign._store import Store
from scalesync._cli import main
from scalesync._toml import ScenarioError
from scalesync.campaigns import (
    BUILTIN,
    campaign_for,
    load_campaign,
    open_campaign,
    report,
    sweep,
)

SMALL = """
[campaign]
name = "small"
seed = 11

[agent]
example = 1

[design]
gains = "paper"

[sweep]
families = ["paper", "random_tree"]
sizes = [3]
seeds = 2
ic_magnitudes = [1, 10]
rho = [1.0]

[simulation]
t_final = 5000.0
tol = 1e-2
"""

VOLATILE = ("wall_time", "worker", "trajectory")


def _stable(records):
    return [{k: v for k, v in r.items() if k not in VOLATILE} for r in records]


def _write(tmp_path, text, name="campaign.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_tasks_keys_hashes_and_seeds():
    spec = parse_campaign(SMALL, "small.toml")
    tasks = spec.tasks()
    assert len(tasks) == 2 * 1 * 2 * 1 * 2
    assert tasks[0].key == "paper/N=3/ic=1/rho=1/rep=0"
    assert len({t.key for t in tasks}) == len(tasks)
    # the config hash changes with what determines a result, and only then
    other = parse_campaign(SMALL.replace("tol = 1e-2", "tol = 1e-3"), "small.toml")
    assert {t.config_hash for t in tasks}.isdisjoint({t.config_hash for t in other.tasks()})
    same = parse_campaign(SMALL.replace('name = "small"', 'name = "renamed"'), "x.toml")
    assert [t.config_hash for t in same.tasks()] == [t.config_hash for t in tasks]
    a, b = tasks[0].seeds(), tasks[1].seeds()
    assert a[0].generate_state(2).tolist() != b[0].generate_state(2).tolist()


def test_a_retried_run_reproduces_its_result_exactly():
    task = parse_campaign(SMALL, "small.toml").tasks()[5]
    first, second = run_task(task), run_task(task)
    assert first["status"] == "synchronized"
    assert _stable([first]) == _stable([second])


def test_run_errors_and_budgets_are_records_not_exceptions():
    spec = parse_campaign(SMALL.replace("[simulation]", "[simulation]\nmax_steps = 3"), "s.toml")
    rec = run_task(spec.tasks()[0])
    assert rec["status"] == "budget" and not rec["converged"] and "step budget" in rec["message"]
    text = SMALL.replace('"random_tree"]', '"scale_free"]') + "\n[families.scale_free]\nm = 0\n"
    with pytest.raises(ScenarioError, match=r"\[families\.scale_free\] m: must be an integer"):
        parse_campaign(text, "s.toml")  # a bad parameter is refused when the file is read
    good = parse_campaign(text.replace("m = 0", "m = 2"), "s.toml").tasks()[-1]
    # a run that fails anyway (here: a parameter changed behind the parser's back)
    rec = run_task(dataclasses.replace(good, family_params={"m": 0}))
    assert rec["status"] == "error" and "`m` must be >= 1" in rec["message"]
    assert "Traceback" in rec["traceback"]


@pytest.mark.parametrize(
    ("old", "new", "match"),
    [
        (
            '"random_tree"]',
            '"spiral"]',
            r"small\.toml:13: \[sweep\] families: unknown family 'spiral'",
        ),
        (
            "sizes = [3]",
            "sizes = [3, 100]",
            r"\[sweep\] sizes: family 'paper' exists only for sizes \(3, 10\)",
        ),
        ("seed = 11", "seed = -1", r":4: \[campaign\] seed: needs `seed"),
        ("rho = [1.0]", "rho = [0.0]", r"\[sweep\] rho: entries must be > 0"),
        ("seeds = 2", "seeds = 0", r"\[sweep\] seeds: must be an integer >= 1"),
        ("tol = 1e-2", "tol = -1", r"\[simulation\] tol: `tol` must be a finite number > 0"),
        ("tol = 1e-2", "tol = 2.0", r":\d+: \[simulation\] tol: `tol` is a relative .* \(0, 1\)"),
        ("tol = 1e-2", "tol = 1e-2\nrtol = 1.5", r"\[simulation\] rtol: `rtol` must lie in"),
        ("tol = 1e-2", "tol = 1e-2\nmethod = 'RK99'", r"\[simulation\] method: unknown"),
        (
            "tol = 1e-2",
            "tol = 1e-2\nmax_steps = 2.5",
            r"max_steps: `max_steps` must be a positive integer",
        ),
        ("t_final = 5000.0", "t_final = inf", r"t_final: `t_final` must be a finite number"),
        (
            "[simulation]",
            "[families.ring]\nm = 2\n[simulation]",
            r"\[families\.ring\]: family 'ring' is not listed",
        ),
        (
            "[simulation]",
            "[families.random_tree]\nm = 2\n[simulation]",
            r"\[families\.random_tree\] m: not a parameter",
        ),
    ],
)
def test_campaign_file_errors_name_key_and_line(old, new, match):
    with pytest.raises(ScenarioError, match=match):
        parse_campaign(SMALL.replace(old, new), "small.toml")


def test_builtin_campaigns_parse():
    for name in BUILTIN:
        spec = load_campaign(name)
        assert spec.tasks() and spec.name == name


@pytest.fixture(scope="module")
def small_results(tmp_path_factory):
    out = tmp_path_factory.mktemp("small")
    path = out / "small.toml"
    path.write_text(SMALL)
    campaign = sweep(path, out=out / "results", progress=False)
    return campaign


def test_sweep_stores_every_run_with_its_provenance(small_results):
    c = small_results
    assert c.complete and c.counts == {"synchronized": 8}
    records = c.records()
    assert len(records) == 8 and all(r["converged"] for r in records)
    for r in records:
        assert r["settling_time"] > 0 and r["floor"] > 0 and r["n_steps"] > 0
        # no protocol beats what its saturated inputs allow
        assert r["settling_time"] >= r["input_floor"] > 0
        assert 0 < r["saturated_fraction"] <= 1 or r["ic_magnitude"] == 1
    with sqlite3.connect(c.folder / "campaign.sqlite") as db:
        assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        meta = dict(db.execute("SELECT k, v FROM meta").fetchall())
    assert "scalesync" in meta["versions"] and "distributed" in meta["versions"]
    assert 'name = "small"' in meta["campaign_file"]


def test_store_of_an_older_version_gains_the_new_fields(small_results, tmp_path):
    """A store written before `input_floor` existed opens, keeps its runs, and reads the
    new field as missing."""
    old = tmp_path / "old"
    old.mkdir()
    fields = [f for f in RECORD_FIELDS if f != "input_floor"]
    record = small_results.records()[0]
    with sqlite3.connect(old / Store.FILENAME) as db:
        db.execute(
            f"CREATE TABLE runs ({', '.join(fields)}, finished_at REAL, "
            "PRIMARY KEY (key, config_hash))"
        )
        db.execute(
            f"INSERT INTO runs ({', '.join(fields)}, finished_at) VALUES "
            f"({', '.join('?' for _ in range(len(fields) + 1))})",
            [record[f] for f in fields] + [0.0],
        )
    with Store(old) as store:
        (back,) = store.records()
        assert back["input_floor"] is None and back["key"] == record["key"]
        store.put(record)  # the new field is written from now on
        (back,) = store.records()
        assert back["input_floor"] == pytest.approx(record["input_floor"])


def test_rerun_skips_what_is_stored(small_results):
    c = small_results
    with sqlite3.connect(c.folder / "campaign.sqlite") as db:
        before = db.execute("SELECT key, finished_at FROM runs ORDER BY key").fetchall()
    again = sweep(c.spec, out=c.folder, progress=False)
    with sqlite3.connect(c.folder / "campaign.sqlite") as db:
        after = db.execute("SELECT key, finished_at FROM runs ORDER BY key").fetchall()
    assert again.complete and before == after


def test_parquet_export(small_results):
    import pandas as pd

    path = small_results.to_parquet()
    table = pd.read_parquet(path)
    assert len(table) == 8 and {"key", "settling_time", "status"} <= set(table.columns)


def test_report_html_renders_with_its_figures(small_results, tmp_path):
    html = report(small_results, out=tmp_path / "report")
    assert {p.name for p in (tmp_path / "report").glob("*.png")} == {
        "settling_time_vs_n.png",
        "success_rate.png",
        "settling_time_distribution.png",
    }
    chromium = "/usr/bin/chromium"
    assert Path(chromium).exists(), "Chromium is installed by `make test` (see Makefile)"
    dom = subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            f"--user-data-dir={tmp_path / 'chromium'}",
            "--dump-dom",
            html.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        check=True,
    ).stdout
    assert 'data-figures-shown="3"' in dom
    assert "Campaign small" in dom


def _fault_campaign(tmp_path):
    return _write(tmp_path, SMALL.replace("seeds = 2", "seeds = 1"))


def test_a_killed_worker_loses_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv("SCALESYNC_FAULT_DIR", str(tmp_path))
    c = sweep(
        _fault_campaign(tmp_path),
        out=tmp_path / "r",
        progress=False,
        runner=campaign_faults.kill_worker_once,
    )
    assert (tmp_path / "killed-once").exists()  # the worker really was killed
    assert c.complete and c.counts == {"synchronized": 4}
    victim = next(r for r in c.records() if r["key"] == campaign_faults.VICTIM)
    assert victim["worker"].split(":")[1] != (tmp_path / "killed-once").read_text()


def test_a_run_that_always_kills_its_worker_is_quarantined(tmp_path, monkeypatch):
    monkeypatch.setenv("SCALESYNC_FAULT_DIR", str(tmp_path))
    c = sweep(
        _fault_campaign(tmp_path),
        out=tmp_path / "r",
        progress=False,
        max_worker_deaths=2,
        runner=campaign_faults.kill_worker_always,
    )
    assert c.counts == {"synchronized": 3, "failed": 1}
    victim = next(r for r in c.records() if r["key"] == campaign_faults.VICTIM)
    assert victim["status"] == "failed" and "quarantined" in victim["message"]
    assert math.isinf(victim["settling_time"])
    deaths = (tmp_path / "deaths").read_text().split()
    assert len(deaths) == 2 and len(set(deaths)) == 2


def _stored_runs(store: Path) -> int:
    """Runs in the store so far; 0 until the driver has created the file and its table
    (the file appears before the table: the wait is on the table, not the file)."""
    if not store.exists():
        return 0
    db = sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=10)
    try:
        has_table = db.execute(
            "SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'runs'"
        ).fetchone()
        return int(db.execute("SELECT COUNT(*) FROM runs").fetchone()[0]) if has_table else 0
    except sqlite3.OperationalError:  # the driver holds a write lock, or the file is new
        return 0
    finally:
        db.close()


def test_a_killed_driver_resumes_with_identical_results(tmp_path):
    """The driver is killed once three runs are stored (a condition waited on, up to 120
    s), and the rerun completes with records identical to an uninterrupted campaign's."""
    text = SMALL.replace("seeds = 2", "seeds = 3")
    path = _write(tmp_path, text)
    out = tmp_path / "killed"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "scalesync",
            "sweep",
            str(path),
            "--out",
            str(out),
            "--quiet",
            "--workers",
            "1",
        ],
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    store = out / "campaign.sqlite"
    deadline = time.monotonic() + 120
    stored = 0
    try:
        while time.monotonic() < deadline and proc.poll() is None:
            stored = _stored_runs(store)
            if stored >= 3:
                break
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert 3 <= stored < 12, f"the driver was to be killed mid-campaign ({stored} stored)"
    with sqlite3.connect(store) as db:
        first_pass = {k for (k,) in db.execute("SELECT key FROM runs")}
    resumed = sweep(path, out=out, progress=False)
    assert resumed.complete and resumed.n_runs == 12
    fresh = sweep(path, out=tmp_path / "fresh", progress=False)
    assert _stable(resumed.records()) == _stable(fresh.records())
    assert first_pass < {r["key"] for r in resumed.records()}


def test_cli_sweep_and_report(tmp_path, capsys):
    path = _write(tmp_path, SMALL.replace("seeds = 2", "seeds = 1").replace('"paper", ', ""))
    out = tmp_path / "cli"
    assert main(["sweep", str(path), "--out", str(out), "--quiet", "--parquet"]) == 0
    text = capsys.readouterr().out
    assert "2/2 runs stored" in text and (out / "runs.parquet").exists()
    assert main(["report", str(out)]) == 0
    assert (out / "report" / "report.html").exists()
    assert open_campaign(out).complete
    assert main(["report", str(tmp_path / "nothing")]) == 2


def test_runs_that_differ_only_in_rho_share_network_and_initial_conditions():
    spec = parse_campaign(SMALL.replace("rho = [1.0]", "rho = [0.1, 10.0]"), "s.toml")
    by_rho = {}
    for t in spec.tasks():
        by_rho.setdefault(t.key.replace("rho=0.1/", "").replace("rho=10/", ""), []).append(t)
    for pair in by_rho.values():
        a, b = pair
        assert a.rho != b.rho and a.spawn_key == b.spawn_key and a.key != b.key


def test_campaign_of_an_existing_design_round_trips():
    import scalesync as ss
    from scalesync.campaigns import campaign_for

    d = ss.design(ss.example(1).agent, rho=2.0, coupling_gain=3.0, observer_decay=1.0)
    spec = campaign_for(
        d,
        name="mine",
        seed=4,
        families={"forest": {"n_roots": 2}},
        sizes=(5,),
        seeds=1,
        ic_magnitudes=(1.0,),
    )
    task = spec.tasks()[0]
    assert task.rho == 2.0 and task.design["coupling_gain"] == 3.0
    assert task.family_params == {"n_roots": 2}
    record = run_task(task)
    assert record["status"] == "synchronized", record["message"]


SAMPLED = (
    SMALL.replace("rho = [1.0]", "rho = [1.0]\nsampling_period = [0.2, 0.9]")
    .replace('families = ["paper", "random_tree"]', 'families = ["paper"]')
    .replace("ic_magnitudes = [1, 10]", "ic_magnitudes = [1]")
)


def test_sampling_periods_are_an_axis_with_matched_draws():
    """Each period is a run of its own, keyed by ``h``, on the same network and initial
    states as the other periods; the file round-trips through ``campaign_for``."""
    spec = parse_campaign(SAMPLED, "sampled.toml")
    tasks = spec.tasks()
    assert spec.sampling_periods == (0.2, 0.9) and len(tasks) == 2 * 2
    by_h = {}
    for t in tasks:
        by_h.setdefault(t.sampling_period, []).append(t)
    assert sorted(by_h) == [0.2, 0.9]
    assert "/h=0.2/" in by_h[0.2][0].key
    assert [t.spawn_key for t in by_h[0.2]] == [t.spawn_key for t in by_h[0.9]]
    plain = parse_campaign(SMALL, "small.toml").tasks()
    assert all(t.sampling_period is None and "/h=" not in t.key for t in plain)
    import scalesync as ss

    again = campaign_for(ss.design(ss.example(1).agent), name="x", seed=1,
                         families={"paper": {}}, sizes=(3,), seeds=1, ic_magnitudes=(1.0,),
                         sampling_periods=(0.1, 0.3))  # fmt: skip
    assert again.sampling_periods == (0.1, 0.3) and len(again.tasks()) == 2
    for bad, match in (("[0.2, -0.1]", "entries must be > 0"), ('["fast"]', "must be floats")):
        with pytest.raises(ScenarioError, match=match):
            parse_campaign(SAMPLED.replace("[0.2, 0.9]", bad), "sampled.toml")


def test_a_sampled_campaign_reports_its_margin(tmp_path):
    """Example 1 on the paper's 3-agent network converges at h = 0.2 and not at 0.9
    (measured margin 0.53): the report's margin table and figure say 0.2 / 0.9."""
    c = sweep(_write(tmp_path, SAMPLED), out=tmp_path / "r", progress=False)
    recs = c.records()
    assert {r["sampling_period"] for r in recs} == {0.2, 0.9}
    assert all(r["converged"] == (r["sampling_period"] == 0.2) for r in recs)
    page = report(c).read_text()
    assert "Sampling-period margins" in page
    assert "<td>paper</td><td>3</td><td>0.2</td><td>0.9</td>" in page
    assert (c.folder / "report" / "sampling_margin_vs_n.png").stat().st_size > 1000


def test_delay_and_link_failure_axes_parse_and_run():
    """The delay axes (continuous controllers, or sampled ones with sampling periods) and
    link failures (with sampling periods) are axes too; a run of each records its values
    (one run each, compiled, no cluster)."""
    delayed = SMALL.replace("rho = [1.0]", "rho = [1.0]\ninput_delay = [0.05]\n"
                            "communication_delay = [0.02, 0.1]")  # fmt: skip
    spec = parse_campaign(delayed, "delayed.toml")
    tasks = spec.tasks()
    assert len(tasks) == 2 * parse_campaign(SMALL, "small.toml").tasks().__len__()
    assert "/tau_in=0.05/tau_c=0.02/" in tasks[0].key
    record = run_task(tasks[0])
    assert record["input_delay"] == 0.05 and record["communication_delay"] == 0.02
    assert record["status"] == "synchronized", record["message"]
    lossy = SAMPLED.replace("sampling_period = [0.2, 0.9]",
                            "sampling_period = [0.2]\nlink_failure = [0.0, 0.3]")  # fmt: skip
    spec = parse_campaign(lossy, "lossy.toml")
    assert [t.deployment for t in spec.tasks()][:2] == [
        {"sampling_period": 0.2, "link_failure": 0.0},
        {"sampling_period": 0.2, "link_failure": 0.0},
    ]
    again = parse_campaign(spec_to_toml(spec), "again.toml")
    assert again.deployment == spec.deployment
    for bad, match in (
        ("link_failure = [1.0]", "probabilities in"),
        ("link_failure = [0.1]", "give `sampling_period` too"),
    ):
        with pytest.raises(ScenarioError, match=match):
            parse_campaign(SMALL.replace("rho = [1.0]", f"rho = [1.0]\n{bad}"), "bad.toml")
    both = parse_campaign(SAMPLED.replace("sampling_period = [0.2, 0.9]",
                                          "sampling_period = [0.2]\ninput_delay = [0.1]"),
                          "both.toml")  # fmt: skip
    assert both.tasks()[0].deployment == {"sampling_period": 0.2, "input_delay": 0.1}
