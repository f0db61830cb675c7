"""Headless pygame for the teleop tests: ``SDL_VIDEODRIVER=dummy`` set here, not globally."""

from __future__ import annotations

import os

import pytest


@pytest.fixture
def headless(monkeypatch):
    """pygame without a display (the dummy video driver); skips when pygame is missing."""
    pygame = pytest.importorskip("pygame", reason='the teleop window needs pygame: pip install "sa_gym[teleop]"')
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    monkeypatch.setenv("SDL_AUDIODRIVER", "dummy")
    monkeypatch.setenv("MUJOCO_GL", os.environ.get("MUJOCO_GL", "egl"))
    yield pygame
    pygame.display.quit()
