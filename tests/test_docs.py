"""The README's example and the demo script run as written."""

import re
import runpy
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_readme_example_runs(capsys):
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S)
    assert block is not None
    exec(compile(block.group(1), "README.md", "exec"), {})
    out = capsys.readouterr().out
    assert "double_integrator" in out and "Protocol 4" in out


def test_demo_script_runs(capsys):
    runpy.run_path(str(ROOT / "examples" / "paper_examples.py"), run_name="__main__")
    out = capsys.readouterr().out
    assert "Protocol 4" in out and "Protocol 6" in out and "min Re λ(L̄) = 0.0772" in out
