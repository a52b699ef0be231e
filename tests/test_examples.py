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
