"""``margin(..., store=path)``: each run's verdict is on disk as soon as it is known, and a
search that was stopped or died resumes from them, taking the same path."""

from __future__ import annotations

import json

import pytest

import scalesync as ss

SEARCH = {"families": ["paper"], "sizes": [3], "seeds": 2, "rtol": 0.05, "progress": False}


def _fields(row):
    return (row.value, row.failing, row.beyond, row.runs, row.horizons)


def test_a_stored_search_resumes_without_running_again(tmp_path):
    d = ss.design(ss.example(1).agent)
    path = tmp_path / "not" / "yet" / "runs.jsonl"  # its folders are made
    first = ss.margin(d, "sampling_period", store=path, **SEARCH)
    (row,) = first.rows
    lines = path.read_text().splitlines()
    assert len(lines) == row.runs > 4  # one line per run, each its own verdict
    recs = [json.loads(line) for line in lines]
    assert {r["outcome"] for r in recs} >= {"", row.beyond}
    assert {(r["family"], r["n_agents"]) for r in recs} == {("paper", 3)}

    again = ss.margin(d, "sampling_period", store=path, **SEARCH)
    assert path.read_text().splitlines() == lines  # nothing was simulated again
    assert _fields(again.rows[0]) == _fields(row)

    # a crash: the file ends in the middle of a line, the last runs lost
    keep = len(lines) // 2
    path.write_text("\n".join(lines[:keep]) + "\n" + lines[keep][: len(lines[keep]) // 2])
    resumed = ss.margin(d, "sampling_period", store=path, **SEARCH)
    assert _fields(resumed.rows[0]) == _fields(row)
    after = path.read_text().splitlines()
    assert after[:keep] == lines[:keep]
    assert [json.loads(line) for line in after[keep + 1 :]] == recs[keep:]  # redone, in order


def test_verdicts_another_process_stores_meanwhile_are_read_back(monkeypatch, tmp_path):
    """Two processes on one store (say, one running a value's other seeds beside the
    search): verdicts appended after the search began are read back before it would run
    them. Here the other process appends every verdict but the first while the search's
    first run goes on; the search runs that one alone and finds the same row."""
    import scalesync._simulate as simulation

    d = ss.design(ss.example(1).agent)
    path = tmp_path / "runs.jsonl"
    (row,) = ss.margin(d, "sampling_period", store=path, **SEARCH).rows
    lines = path.read_text().splitlines()
    path.write_text("")
    runs = []
    simulate = simulation.simulate

    def beside(*args, **kwargs):
        if kwargs.get("sampling") is not None:  # a run of the search, not its horizons'
            if not runs:  # the other process's verdicts land while the first goes on
                with open(path, "a") as fh:
                    fh.write("\n".join(lines[1:]) + "\n")
            runs.append(kwargs["sampling"].period)
        return simulate(*args, **kwargs)

    monkeypatch.setattr(simulation, "simulate", beside)
    (again,) = ss.margin(d, "sampling_period", store=path, **SEARCH).rows
    assert len(runs) == 1 < row.runs
    assert _fields(again) == _fields(row)
    assert path.read_text().splitlines()[-1] == lines[0]  # the search's own verdict


def test_a_search_with_other_settings_does_not_reuse_verdicts(tmp_path):
    d = ss.design(ss.example(1).agent)
    path = tmp_path / "runs.jsonl"
    ss.margin(d, "sampling_period", store=path, **SEARCH)
    before = path.read_text().splitlines()
    other = ss.margin(d, "sampling_period", store=path, ic_size=(1e-6, 1e-5), **SEARCH)
    after = path.read_text().splitlines()
    assert after[: len(before)] == before
    assert len(after) - len(before) == other.rows[0].runs  # all simulated, none read back
    searches = {json.loads(line)["search"] for line in after}
    assert len(searches) == 2


def test_a_store_that_is_a_folder_is_refused_before_any_run(tmp_path):
    d = ss.design(ss.example(1).agent)
    with pytest.raises(ValueError, match=r"`store` .* is a folder: pass a file's path"):
        ss.margin(d, "sampling_period", store=tmp_path, **SEARCH)


def test_the_network_that_failed_last_runs_first(tmp_path):
    """Example 1 on 10-agent random trees: the seeds' networks differ in in-degree, so
    near the margin one of them fails where the others pass. After a value at which a
    network failed, the next value starts with it (seen in the store's order). Here
    seed 1 fails first at 0.354, so the invariant is exercised, not met by default."""
    d = ss.design(ss.example(1).agent)
    path = tmp_path / "runs.jsonl"
    m = ss.margin(d, "sampling_period", families=["random_tree"], sizes=[10], seeds=3,
                  rtol=0.05, progress=False, store=path)  # fmt: skip
    recs = [json.loads(line) for line in path.read_text().splitlines()]
    assert len(recs) == m.rows[0].runs
    groups = []  # the runs of each value, in the order the search tried them
    for r in recs:
        if not groups or groups[-1][0] != r["value"]:
            groups.append((r["value"], []))
        groups[-1][1].append((r["seed"], r["outcome"]))
    failed = [next((s for s, what in runs if what), None) for _, runs in groups]
    assert any(s not in (None, 0) for s in failed)  # a network other than the first failed
    for before, (_, runs) in zip(failed, groups[1:], strict=False):
        if before is not None:
            assert runs[0][0] == before
        assert all(what == "" for _, what in runs[:-1])  # a value stops at its first failure


def _tried(path):
    """The values a stored search ran, in order."""
    return [float.fromhex(json.loads(line)["value"]) for line in path.read_text().splitlines()]


def test_a_bracket_that_holds_costs_only_its_two_ends(tmp_path):
    """``start=(lo, hi)`` from a finished search's row: ``lo`` runs (every seed
    synchronizes), then ``hi`` (up to its first failure), and the bracket is already
    within ``rtol``: the same row, without the doubling and bisection."""
    d = ss.design(ss.example(1).agent)
    (row,) = ss.margin(d, "sampling_period", **SEARCH).rows
    path = tmp_path / "runs.jsonl"
    m = ss.margin(d, "sampling_period", start=(row.value, row.failing), store=path, **SEARCH)
    (again,) = m.rows
    tried = _tried(path)
    assert tried[:2] == [row.value, row.value]  # both seeds synchronize at lo
    assert set(tried[2:]) == {row.failing} and len(tried) <= 4
    assert (again.value, again.failing, again.beyond) == (row.value, row.failing, row.beyond)
    assert again.runs == len(tried) < row.runs
    assert m.settings["start"] == [row.value, row.failing]


@pytest.mark.parametrize("where", ["low", "high"])
def test_a_wrong_bracket_widens_to_the_same_margin(tmp_path, where):
    """A guess wholly below the margin (both ends synchronize) doubles on from ``hi``; one
    wholly above (``lo`` fails) halves from ``lo``. Either way the search brackets the
    same boundary as a search from one value: the two brackets overlap."""
    d = ss.design(ss.example(1).agent)
    (row,) = ss.margin(d, "sampling_period", **SEARCH).rows
    lo, hi = (0.5 * row.value, 0.8 * row.value) if where == "low" else (
        1.5 * row.failing, 2.0 * row.failing)  # fmt: skip
    path = tmp_path / "runs.jsonl"
    (found,) = ss.margin(d, "sampling_period", start=(lo, hi), store=path, **SEARCH).rows
    tried = _tried(path)
    if where == "low":
        assert tried[:4] == [lo, lo, hi, hi] and tried[4] == 2.0 * hi
    else:
        assert tried[0] == lo and tried[1] == 0.5 * lo  # lo failed at its first seed
    assert found.value < found.failing <= found.value * (1 + SEARCH["rtol"]) * (1 + 1e-12)
    assert found.value < row.failing and row.value < found.failing
