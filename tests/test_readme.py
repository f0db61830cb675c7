"""The README's Python examples run as written (docs drift otherwise)."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"```python\n(.*?)```", README.read_text(), re.S)


def _block_param(k: int):
    """Blocks that start worker processes take several seconds: slow."""
    slow = "SubprocVecEnv" in BLOCKS[k]
    return pytest.param(k, id=f"block{k}", marks=[pytest.mark.slow] if slow else [])


@pytest.mark.parametrize("k", [_block_param(k) for k in range(len(BLOCKS))])
def test_readme_python_block_runs_alone(k, tmp_path):
    """Each block, pasted alone into a fresh interpreter (``python -c``, nothing prepended),
    in an empty working directory (files it writes land there)."""
    proc = subprocess.run([sys.executable, "-c", BLOCKS[k]], cwd=tmp_path, capture_output=True, text=True,
                          check=False)
    assert proc.returncode == 0, f"README.md Python block {k} failed:\n{BLOCKS[k]}\n{proc.stderr[-3000:]}"


def test_readme_has_the_two_quick_start_commands():
    text = README.read_text()
    quick = text.split("## Quick start", 1)[1].split("##", 1)[0]
    commands = re.findall(r"```bash\n(.*?)```", quick, re.S)
    assert len(commands) == 2 and all(c.strip().startswith("pip install") for c in commands)
    assert "<!-- test-command -->" in quick


@pytest.mark.slow
def test_readme_vector_env_note_plain_id_fails_in_subproc_workers():
    """What the README's vector-env note says: from ``python -c`` (no importable main), SB3's
    default ``SubprocVecEnv`` workers do not know the plain id; the module-qualified id (the
    README block above) works."""
    script = ("import sa_gym\n"
              "from stable_baselines3.common.env_util import make_vec_env\n"
              "from stable_baselines3.common.vec_env import SubprocVecEnv\n"
              "make_vec_env('sa_gym/RobotDocking-v0', n_envs=2, vec_env_cls=SubprocVecEnv).close()\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=False)
    assert proc.returncode != 0 and "NamespaceNotFound: Namespace sa_gym not found" in proc.stderr, proc.stderr[-3000:]
    assert "NamespaceNotFound" in README.read_text() and "sa_gym:sa_gym/" in README.read_text()


@pytest.mark.slow
def test_readme_vector_env_note_training_make_vec_env_takes_plain_ids():
    script = ("from sa_gym.training import make_vec_env\n"
              "venv = make_vec_env('sa_gym/RobotDocking-v0', n_envs=2, vec_env='subproc')\n"
              "assert venv.reset()['laser'].shape[0] == 2\n"
              "venv.close()\n")
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert 'make_vec_env(..., vec_env="subproc")' in README.read_text()
