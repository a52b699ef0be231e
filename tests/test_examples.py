"""The quick examples a newcomer runs first must keep working (the assembly example is
covered by the end-to-end tests)."""

import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("name", ["01_generate_puzzle.py", "02_match_two_pieces.py"])
def test_example_runs(name, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(EXAMPLES / name), run_name="__main__")
    out = capsys.readouterr().out
    assert "piece" in out or "best pair" in out


@pytest.mark.slow
def test_gym_doc_example_runs(capsys):
    """The example of docs/gym.md, as it stands: the scripted expert and a random policy
    through jigsawbot/SeamInsertion-v0 (about 30 s)."""
    pytest.importorskip("gymnasium")
    import re

    doc = (EXAMPLES.parent / "docs" / "gym.md").read_text(encoding="utf-8")
    block = re.search(r"## The expert and a random policy\n\n```python\n(.*?)```", doc, re.S).group(1)
    exec(compile(block, "docs/gym.md", "exec"), {"__name__": "__main__"})
    out = capsys.readouterr().out
    assert re.search(r"expert: 3/3, random: [0-3]/3", out), out
