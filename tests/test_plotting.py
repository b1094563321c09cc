"""Figures: the paper's layout (every state of every agent against the exosystem)."""

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import pytest

import scalesync as ss
from scalesync import plotting


@pytest.fixture(scope="module")
def sim():
    return ss.simulate(
        ss.example(2).design(), ss.networks.paper_network(2), t_final=5.0, seed=0, progress=False
    )


def test_states_figure_has_a_panel_per_state_with_every_agent(sim):
    fig = plotting.plot_states(sim)
    panels = [ax for ax in fig.axes if ax.get_visible()]
    assert len(panels) == 7
    assert all(len(ax.lines) == 10 + 1 for ax in panels)  # 10 agents + the exosystem
    plt.close(fig)


def test_error_and_inputs_figures(sim):
    fig = plotting.plot_sync_error(sim)
    assert fig.axes[0].get_yscale() == "log"
    plt.close(fig)
    fig = plotting.plot_inputs(sim)
    assert len(fig.axes) == 3 and max(abs(v) for v in fig.axes[0].get_ylim()) <= 1.2
    plt.close(fig)


def test_save_figures_writes_pngs(sim, tmp_path):
    paths = plotting.save_figures(sim, tmp_path, prefix="ex2_")
    assert [p.name for p in paths] == ["ex2_states.png", "ex2_sync_error.png", "ex2_inputs.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def test_many_agents_are_subsampled():
    sim = ss.simulate(
        ss.design(ss.example(1).agent),
        ss.networks.random_tree(300, seed=0),
        t_final=1.0,
        seed=0,
        progress=False,
    )
    fig = plotting.plot_states(sim, max_agents=20)
    assert len(fig.axes[0].lines) == 21
    plt.close(fig)
