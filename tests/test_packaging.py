"""The wheel ships every asset (a non-editable install must find them all)."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_assets_dir_resolves_in_source_checkout():
    from sa_gym.paths import asset_path, assets_dir

    assert (assets_dir() / "indoor" / "scenarios" / "office.json").is_file()
    with pytest.raises(FileNotFoundError, match="not found"):
        asset_path("indoor", "nope.xml")


@pytest.mark.slow
def test_wheel_contains_every_asset(tmp_path):
    """Builds the wheel (needs the build backend from the package index) and lists it."""
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(ROOT), "--no-deps", "-w", str(tmp_path), "-q"],
                   check=True)
    wheel = next(tmp_path.glob("sa_gym-*.whl"))
    names = set(zipfile.ZipFile(wheel).namelist())
    assets = [p.relative_to(ROOT / "assets").as_posix() for p in (ROOT / "assets").rglob("*") if p.is_file()]
    assert assets
    missing = [a for a in assets if f"sa_gym/assets/{a}" not in names]
    assert not missing, f"assets missing from the wheel: {missing}"
    recipes = [p.name for p in (ROOT / "agents").glob("*.json")]
    assert recipes and all(f"sa_gym/agents/{r}" in names for r in recipes)
    assert not any(n.startswith(("agents/", "scripts/", "tests/")) for n in names)
