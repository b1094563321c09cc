"""The README's example and the demo script run as written."""

import re
import runpy
from pathlib import Path

import scalesync as ss

ROOT = Path(__file__).resolve().parents[1]


def test_readme_example_runs(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S)
    assert block is not None
    exec(compile(block.group(1), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "double_integrator" in out and "Protocol 4" in out and "synchronized" in out
    assert ss.Simulation.load(tmp_path / "example.h5").network.n_agents == 10


def test_demo_writes_the_four_runs(tmp_path, capsys):
    demo = runpy.run_path(str(ROOT / "examples" / "paper_examples.py"))
    sims = demo["run"](tmp_path)
    assert [s.status for s in sims] == ["synchronized"] * 4
    assert [s.network.n_agents for s in sims] == [3, 10, 3, 10]
    for prefix in (
        "example1_3agents_",
        "example1_10agents_",
        "example2_3agents_",
        "example2_10agents_",
    ):
        for name in (
            "states.png",
            "sync_error.png",
            "inputs.png",
            "simulation.h5",
            "simulation.csv",
        ):
            assert (tmp_path / f"{prefix}{name}").exists()
    assert "figures and data written to" in capsys.readouterr().out


def test_every_public_class_and_function_is_in_the_api_reference():
    """Each class and function of ``scalesync.__all__`` has an entry in docs/api.rst (the
    constants and the two submodules are described in its text)."""
    text = (ROOT / "docs" / "api.rst").read_text()
    listed = set(re.findall(r"^   ([\w.]+)\s*$", text, re.M))
    public = [name for name in ss.__all__ if callable(getattr(ss, name))]
    assert "linear_sampling_margin" in public
    assert [name for name in public if name not in listed] == []
