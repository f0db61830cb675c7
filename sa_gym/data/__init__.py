"""Recorded demonstrations: `Episode`, `DemoDataset` (.npz with schema version, atomic
writes), collection with simulated operators, Minari export/import (optional extra)."""

from sa_gym.data.dataset import SCHEMA_VERSION, DemoDataset, Episode, format_summary, load_dataset

__all__ = [
    "SCHEMA_VERSION",
    "DemoDataset",
    "Episode",
    "collect_demonstrations",
    "collect_paper_dataset",
    "format_summary",
    "from_minari",
    "load_dataset",
    "to_minari",
]


def __getattr__(name):  # lazy: collection imports gymnasium and the operators
    if name in ("collect_demonstrations", "collect_paper_dataset"):
        from sa_gym.data import collect

        return getattr(collect, name)
    if name in ("to_minari", "from_minari"):
        from sa_gym.data import minari_io

        return getattr(minari_io, name)
    raise AttributeError(f"module 'sa_gym.data' has no attribute {name!r}")
