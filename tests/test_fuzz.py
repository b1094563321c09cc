"""Malformed input of every kind, drawn by Hypothesis: the answer is always a scalesync
error (or ``ValueError``/``TypeError``) naming the problem, raised before any work; on
the command line exit code 2 and one line. Never another exception, never a hang.

The integrators are replaced by a stub for these tests: a drawn input that happens to be
valid reaches the stub, which ends the run with a recognisable error instead of
simulating.
"""

from __future__ import annotations

import textwrap

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import scalesync as ss
from conftest import TINY_CAMPAIGN as CAMPAIGN
from scalesync._campaign import _sweep
from scalesync._campaign._spec import parse_campaign
from scalesync._cli import main

STUB = "stub: the simulation was reached"

#: Invalid values of every simulate() option (each one alone must be refused).
BAD = {
    "t_final": [-1.0, 0.0, np.nan, np.inf, "x", [1.0]],
    "until": [0.0, -1.0, 1.0, 2.0, np.nan, "x", np.inf],
    "rtol": [0.0, -1e-3, 1.0, 5.0, 1e-20, np.nan, "x"],
    "atol": [0.0, -1.0, np.nan, "x"],
    "t_eval": [[3.0, 1.0], [-1.0, 1.0], [0.0, 1e9], [[0.0, 1.0]], [], [np.nan], "abc"],
    "max_points": [0, 1, 2.5, "x", True, -5],
    "ic_size": [(5.0, 1.0), (-1.0, 1.0), (1.0,), (1.0, 2.0, 3.0), "ab", (0.0, 0.0), (1.0, np.inf)],
    "seed": [-1, 1.5, "s", [1, 2]],
    "saturation": [0.0, -1.0, np.nan, [1.0, 2.0], "x"],
    "threads": [0, 1.5, True, "2", 10**6],
    "max_steps": [0, -1, 2.5, True, "x"],
    "max_wall_time": [0.0, -1.0, np.nan, "x"],
    "engine": ["fortran", 3, None],
    "method": ["Euler", 5],
    "x0": [np.full((3, 2), np.nan), np.zeros((2, 2)), np.full((3, 2), 1e200), "x"],
    "progress": ["yes", 2],
}


@pytest.fixture
def stubbed(monkeypatch):
    def stub(*args, **kwargs):
        raise ss.ScalesyncError(STUB)

    for engine in (ss.engines.NumbaEngine, ss.engines.ScipyEngine, ss.engines.JaxEngine):
        monkeypatch.setattr(engine, "run", stub)
    monkeypatch.setattr(_sweep, "_execute", stub)


DESIGN = ss.design(ss.example(1).agent)
NET = ss.networks.paper_network(1)


@given(
    choice=st.dictionaries(st.sampled_from(sorted(BAD)), st.integers(0, 6), min_size=1, max_size=4)
)
@settings(max_examples=400, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_bad_api_options_are_refused_before_any_work(stubbed, choice):
    kwargs = {k: BAD[k][i % len(BAD[k])] for k, i in choice.items()}
    kwargs.setdefault("seed", 0)
    kwargs.setdefault("progress", False)
    with pytest.raises((ValueError, TypeError, ss.ScalesyncError)) as exc:
        ss.simulate(DESIGN, NET, **kwargs)
    assert STUB not in str(exc.value), kwargs


SCENARIO = """\
[agent]
example = 1
[design]
rho = 1.0
[network]
generator = "random_tree"
n_agents = 5
extra_edges = 2
seed = 1
[simulation]
t_final = 20.0
until = 1e-3
seed = 7
ic_size = [1.0, 2.0]
rtol = 1e-6
"""

#: TOML values of every type and range.
JUNK = [
    "-1", "0", "1.5", "2.0", '"x"', '""', "[]", "[[1, 2], [3]]", "{ a = 1 }", "true",
    "nan", "inf", "-inf", "99999999999", "1e308", '["a", 1]', "[1.0, 2.0, 3.0]", "3",
]  # fmt: skip


def _mutate(text: str, edits: list[tuple[int, int, int]]) -> str:
    lines = text.splitlines()
    for line, kind, junk in edits:
        k = line % len(lines)
        if kind == 0 and "=" in lines[k]:
            key = lines[k].split("=")[0].strip()
            lines[k] = f"{key} = {JUNK[junk % len(JUNK)]}"
        elif kind == 1:
            lines[k] = ""  # a key or a table header disappears
        elif kind == 2:
            lines.insert(k, f"unknown_key = {JUNK[junk % len(JUNK)]}")
    return "\n".join(lines) + "\n"


EDITS = st.lists(
    st.tuples(st.integers(0, 40), st.integers(0, 2), st.integers(0, 40)), min_size=1, max_size=3
)


@given(edits=EDITS)
@settings(max_examples=300, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_malformed_scenario_files_get_one_line_and_exit_2(stubbed, tmp_path, capsys, edits):
    capsys.readouterr()  # what earlier examples printed
    path = tmp_path / "s.toml"
    path.write_text(_mutate(SCENARIO, edits))
    code = main(["simulate", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert err.startswith("scalesync: error:") and "\n" not in err, err


@given(edits=EDITS)
@settings(max_examples=400)
def test_malformed_campaign_files_are_refused_or_parse(edits):
    text = _mutate(CAMPAIGN, edits)
    try:
        spec = parse_campaign(text, "c.toml")
    except (ValueError, TypeError, ss.ScalesyncError) as exc:
        assert "\n" not in str(exc).strip() or "c.toml" in str(exc)
        return
    assert spec.tasks()


TOKENS = [
    "example", "design", "simulate", "sweep", "report", "1", "2", "3", "10", "--agents",
    "--out", "--t-final", "--until", "--seed", "--ic-size", "--gains", "paper", "designed",
    "--workers", "--max-worker-deaths", "-1", "0", "x", "1e309", "nan", "--quiet",
    "--csv-every", "--no-csv", "--controller", "--scheduler", "--parquet", "example1", "",
]  # fmt: skip


@given(argv=st.lists(st.sampled_from(TOKENS), min_size=1, max_size=8))
@settings(max_examples=400, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_random_command_lines_exit_cleanly(stubbed, tmp_path, capsys, monkeypatch, argv):
    monkeypatch.chdir(tmp_path)
    capsys.readouterr()  # what earlier examples printed
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "o")]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: a usage error (2) or --help (0)
        assert exc.code in (0, 2)
        return
    err = capsys.readouterr().err.strip()
    assert code in (0, 1, 2), (argv, err)
    if code == 2:
        assert err.startswith("scalesync: error:") and "\n" not in err, (argv, err)


def test_the_stub_is_reached_by_a_valid_input(stubbed, tmp_path, capsys):
    """The fuzz tests can fail: a valid scenario does reach the (stubbed) simulation."""
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(SCENARIO))
    assert main(["simulate", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    assert STUB in capsys.readouterr().err
