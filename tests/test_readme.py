"""The README's Python examples run as written, in this process, on a real smoke `train` output
standing in for runs/train. The Brax PPO example is left out: its million steps are the baselines'
job (tests/test_baselines.py runs the same trainer at smoke sizes)."""

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parent.parent / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


def test_the_readme_has_its_examples():
    assert len(BLOCKS) == 4 and sum("ppo.train(" in b for b in BLOCKS) == 1


@pytest.mark.parametrize("i", [i for i, b in enumerate(BLOCKS) if "ppo.train(" not in b])
def test_readme_example_runs(i, smoke_run, tmp_path, monkeypatch):
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "train").symlink_to(smoke_run[0])
    monkeypatch.chdir(tmp_path)
    exec(compile(BLOCKS[i], f"README.md example {i + 1}", "exec"), {})
