"""Every code block in README.md and docs/ runs (or, for command lines, parses).

* ``python`` blocks run in a fresh namespace, in a temporary folder;
* ``toml`` blocks are campaign or scenario files: each is read and checked as the command
  line would read it;
* ``sh`` blocks: every ``scalesync ...`` line parses with the real argument parser;
* ``text`` blocks are formulas and layouts, not code; ``{directive}`` blocks are the
  site's (toctrees), checked by building it.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from conftest import TINY_CAMPAIGN
from scalesync._campaign import load_campaign
from scalesync._cli import build_parser
from scalesync._scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: A fenced block: its language (or a MyST directive such as ``{toctree}``) and its text.
FENCE = re.compile(r"^```(\{[\w-]+\}|\w*)\n(.*?)^```", re.S | re.M)


def _blocks(language: str) -> list[tuple[str, int, str]]:
    out = []
    for path in DOCS:
        text = path.read_text()
        for match in FENCE.finditer(text):
            if match.group(1) == language:
                line = text[: match.start()].count("\n") + 1
                out.append((path.name, line, match.group(2)))
    return out


def test_every_block_has_a_language():
    """A bare fence would be skipped silently: every block says what it is."""
    bare = [(name, line) for name, line, _ in _blocks("")]
    assert not bare


@pytest.mark.parametrize(("name", "line", "code"), _blocks("python"), ids=lambda v: str(v)[:20])
def test_python_blocks_run(name, line, code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "campaign.toml").write_text(TINY_CAMPAIGN)  # what the block sweeps
    exec(compile(code, f"{name}:{line}", "exec"), {"__name__": "__main__"})


@pytest.mark.parametrize(("name", "line", "code"), _blocks("toml"), ids=lambda v: str(v)[:20])
def test_toml_blocks_are_accepted(name, line, code, tmp_path):
    path = tmp_path / "block.toml"
    path.write_text(code)
    if "[campaign]" in code:
        spec = load_campaign(path)
        assert spec.tasks()
    else:
        scenario = load_scenario(path)
        assert scenario.network.n_agents >= 1


@pytest.mark.parametrize(("name", "line", "code"), _blocks("sh"), ids=lambda v: str(v)[:20])
def test_command_lines_parse(name, line, code):
    parser = build_parser()
    commands = [c.split("#")[0].strip() for c in code.splitlines()]
    commands = [c for c in commands if c.startswith("scalesync ")]
    for command in commands:
        argv = shlex.split(command)[1:]
        if argv in (["--help"], ["--version"]):
            continue
        args = parser.parse_args(argv)  # SystemExit(2) on a documented command that is wrong
        assert callable(args.func)
