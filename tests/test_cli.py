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


DEPLOYED = """\
[agent]
example = 1
[network]
generator = "paper"
number = 1
[simulation]
t_final = 1.0
seed = 7
[sampling]
period = 0.1
offsets = "random"
jitter = 0.01
[delay]
input = [0.0, 0.05, 0.1]
communication = 0.2
history = "zero"
[noise]
measurement = 1e-3
process = 1e-4
[switching]
networks = [{ generator = "paper", number = 1 }, { generator = "path", n_agents = 3 }]
dwell = 0.5
link_failure = 0.1
"""


def test_scenario_deployment_tables_are_simulate_options(tmp_path):
    """[sampling], [delay], [noise] and [switching] become simulate's option objects, and
    the scenario runs as simulate does with them (method ZOHD: sampled, with delays)."""
    import numpy as np

    from scalesync.engines import NumbaEngine

    scenario = load_scenario(_write(tmp_path, DEPLOYED))
    o = scenario.options
    clocks, noise = o["sampling"], o["noise"]
    assert (clocks.period, clocks.offsets, clocks.jitter) == (0.1, "random", 0.01)
    assert (noise.measurement, noise.process) == (1e-3, 1e-4)
    np.testing.assert_array_equal(o["delay"].input, [0.0, 0.05, 0.1])
    assert o["delay"].communication == 0.2 and o["delay"].history == "zero"
    sw = o["switching"]
    assert (sw.dwell, sw.link_failure, len(sw.networks)) == (0.5, 0.1, 2)
    assert sw.networks[1].expanded_laplacian().toarray().tolist() == (
        ss.networks.path(3).expanded_laplacian().toarray().tolist()
    )
    python = NumbaEngine(jit=False)
    a = ss.simulate(scenario.design, scenario.network, **o, engine=python, progress=False)
    b = ss.simulate(scenario.design, ss.networks.paper_network(1), t_final=1.0, seed=7,
                    sampling=ss.Sampling(period=0.1, offsets="random", jitter=0.01),
                    delay=ss.Delay(input=np.array([0.0, 0.05, 0.1]), communication=0.2,
                                   history="zero"),
                    noise=ss.Noise(measurement=1e-3, process=1e-4),
                    switching=ss.Switching([ss.networks.paper_network(1), ss.networks.path(3)],
                                           dwell=0.5, link_failure=0.1),
                    engine=python, progress=False)  # fmt: skip
    assert a.settings["method"] == "ZOHD"
    np.testing.assert_array_equal(a.x, b.x)


@pytest.mark.parametrize(
    ("replace", "match"),
    [
        (("period = 0.1\n", ""), r"\[sampling\]: missing key `period`"),
        (("period = 0.1", "period = -0.1"), r":10: \[sampling\] period: `period` must be"),
        (("jitter = 0.01", "jitter = 0.01\ncolour = 1"), r":13: \[sampling\] colour: unknown"),
        (("input = [0.0, 0.05, 0.1]", "input = -1.0"), r":14: \[delay\] input: `input` must"),
        (("measurement = 1e-3", "measurement = -1.0"), r":18: \[noise\] measurement: `meas"),
        (('{ generator = "path", n_agents = 3 }', '{ generator = "spiral", n_agents = 3 }'),
         r":21: \[switching\] networks: network 1: generator: unknown generator 'spiral'"),
        (("networks = [", "networks = 3\n# ["), r":21: \[switching\] networks: must be a list"),
        (('offsets = "random"', "offsets = [0.0, 0.01]"),
         r":11: \[sampling\] offsets: `sampling.offsets` has 2 entries"),
    ],
)  # fmt: skip
def test_deployment_table_errors_name_the_key_and_line(tmp_path, replace, match):
    path = _write(tmp_path, DEPLOYED.replace(*replace))
    with pytest.raises(ScenarioError, match=match):
        load_scenario(path).run(progress=False)
