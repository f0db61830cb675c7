"""Where the package's data files live.

In a wheel the top-level ``assets/`` folder is shipped as ``sa_gym/assets``; in a source
checkout (editable install or ``PYTHONPATH=.``) it is the repository's ``assets/``.
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parent


def assets_dir() -> Path:
    """Return the directory holding the bundled MJCF models and scenario files."""
    for candidate in (_PACKAGE_DIR / "assets", _PACKAGE_DIR.parent / "assets"):
        if (candidate / "indoor").is_dir():
            return candidate
    raise FileNotFoundError(
        f"sa_gym assets not found next to {_PACKAGE_DIR}: reinstall the package "
        "(`pip install .`) or run from a source checkout that has an `assets/` folder"
    )


def asset_path(*parts: str) -> Path:
    """Path of one bundled asset, e.g. ``asset_path("indoor", "robot.xml")``."""
    path = assets_dir().joinpath(*parts)
    if not path.exists():
        raise FileNotFoundError(f"bundled asset {'/'.join(parts)!r} not found in {assets_dir()}")
    return path
