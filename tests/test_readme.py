"""The README's Python examples run as written (docs drift otherwise)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


@pytest.mark.parametrize("k", range(len(BLOCKS)))
def test_readme_python_block_runs(k, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    prelude = "import gymnasium as gym\nimport sa_gym\n"
    exec(compile(prelude + BLOCKS[k], f"README.md block {k}", "exec"), {})


def test_readme_has_the_two_quick_start_commands():
    text = README.read_text()
    quick = text.split("## Quick start", 1)[1].split("##", 1)[0]
    commands = re.findall(r"```bash\n(.*?)```", quick, re.S)
    assert len(commands) == 2 and all(c.strip().startswith("pip install") for c in commands)
    assert "<!-- test-command -->" in quick
