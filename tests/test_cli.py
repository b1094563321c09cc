"""The command line and scenario files: outputs, help, and errors that name key and line."""

import textwrap

import pytest

import scalesync as ss
from scalesync._cli import main
from scalesync._scenario import ScenarioError, load_model, load_scenario


def _write(tmp_path, text, name="scenario.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_example_command_writes_figures_and_data(tmp_path, capsys):
    out = tmp_path / "ex1"
    assert main(["example", "1", "--agents", "3", "--out", str(out), "--quiet"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == [
        "inputs.png",
        "simulation.csv",
        "simulation.h5",
        "states.png",
        "summary.txt",
        "sync_error.png",
    ]
    assert "synchronized" in capsys.readouterr().out
    sim = ss.Simulation.load(out / "simulation.h5")
    assert sim.network.n_agents == 3 and sim.design.protocol.number == 4


def test_design_command_and_controller_export(tmp_path, capsys):
    model = _write(
        tmp_path,
        """
        [agent]
        A = [[0.0, 1.0], [0.0, 0.0]]
        B = [[0.0], [1.0]]
        C = [[1.0, 0.0]]
        [design]
        rho = 2.0
    """,
        "model.toml",
    )
    assert main(["design", str(model), "--controller", str(tmp_path / "ctrl.json")]) == 0
    out = capsys.readouterr().out
    assert "Protocol 4" in out and "double_integrator holds" in out
    assert (tmp_path / "ctrl_root.json").exists() and (tmp_path / "ctrl_agent.json").exists()
    assert load_model(model).rho == 2.0


SCENARIO = """
    [agent]
    example = 2
    [design]
    gains = "paper"
    [network]
    generator = "random_tree"
    n_agents = 12
    extra_edges = 6
    seed = 3
    [simulation]
    t_final = 5.0
    seed = 7
    ic_size = [1.0, 2.0]
"""


@pytest.mark.slow
def test_simulate_command(tmp_path, capsys):
    path = _write(tmp_path, SCENARIO)
    out = tmp_path / "run"
    assert main(["simulate", str(path), "--out", str(out), "--quiet"]) == 0
    sim = ss.Simulation.load(out / "simulation.h5")
    assert sim.network.n_agents == 12 and sim.t[-1] == pytest.approx(5.0)
    assert sim.settings["seed"] == "7"


def test_scenario_with_edges_and_file(tmp_path):
    edges = tmp_path / "edges.csv"
    edges.write_text("# j, i, w\n0, 1, 1.0\n1, 2, 0.5\n")
    path = _write(
        tmp_path,
        """
        [agent]
        example = 1
        [network]
        generator = "file"
        file = "edges.csv"
        n_agents = 3
        roots = [0]
        [simulation]
        seed = 1
        t_final = 1.0
    """,
    )
    scenario = load_scenario(path)
    assert scenario.network.expanded_laplacian()[2, 1] == -0.5


@pytest.mark.parametrize(
    ("replace", "match"),
    [
        (
            ("n_agents = 12", "n_agents = 12\ncolour = 3"),
            r"scenario\.toml:9: \[network\] colour: unknown key",
        ),
        (
            ('generator = "random_tree"', 'generator = "spiral"'),
            r":7: \[network\] generator: unknown generator 'spiral'",
        ),
        (
            ("extra_edges = 6", "extra_edges = -6"),
            r":9: \[network\] extra_edges: `extra_edges` must be >= 0",
        ),
        (("t_final = 5.0", "t_final = -5.0"), r":12: \[simulation\] t_final: `t_final` must be"),
        (('gains = "paper"', 'gains = "paper"\nrho = 0'), r":6: \[design\] rho: `rho` must be"),
        (("example = 2", "example = 3"), r":3: \[agent\] example: must be 1 or 2"),
        (("seed = 7", ""), r"\[simulation\]: missing `seed"),
        (("[simulation]", "[simulaton]"), r"\[simulaton\]: unknown table"),
        (("ic_size = [1.0, 2.0]", "ic_size = [1.0, 2.0"), r"not valid TOML"),
    ],
)
def test_scenario_errors_name_the_key_and_line(tmp_path, replace, match):
    text = textwrap.dedent(SCENARIO).replace(*replace)
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    with pytest.raises(ScenarioError, match=match):
        load_scenario(path).run(progress=False)


def test_cli_reports_errors_without_a_traceback(tmp_path, capsys):
    path = _write(tmp_path, SCENARIO.replace("example = 2", "example = 5"))
    assert main(["simulate", str(path), "--out", str(tmp_path / "x"), "--quiet"]) == 2
    assert "scalesync: error:" in capsys.readouterr().err


@pytest.mark.parametrize("command", [[], ["example"], ["design"], ["simulate"]])
def test_help_explains_every_option(command, capsys):
    with pytest.raises(SystemExit) as info:
        main([*command, "--help"])
    assert info.value.code == 0
    text = capsys.readouterr().out
    assert "usage: scalesync" in text
    if command == ["example"]:
        for option in (
            "--agents",
            "--gains",
            "--t-final",
            "--until",
            "--seed",
            "--ic-size",
            "--out",
        ):
            assert option in text


def test_scenario_with_explicit_initial_conditions(tmp_path):
    path = _write(
        tmp_path,
        """
        [agent]
        example = 1
        [network]
        generator = "paper"
        number = 1
        [simulation]
        t_final = 1.0
        x0 = [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]
        xr0 = [0.0, 1.0]
        controller0 = [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]]
    """,
    )
    sim = load_scenario(path).run(progress=False)
    assert sim.x[0].tolist() == [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]
    bad = path.read_text().replace("xr0 = [0.0, 1.0]", "xr0 = [0.0, 1.0, 2.0]")
    path.write_text(bad)
    with pytest.raises(ScenarioError, match=r":10: \[simulation\] xr0: `xr0` must have shape"):
        load_scenario(path).run(progress=False)
