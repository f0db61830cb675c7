"""Recorded demonstrations: `Episode`, `DemoDataset` (.npz with schema version, atomic
writes), the `DemonstrationRecorder` wrapper that makes them, collection with simulated
operators, Minari export/import (optional extra)."""

from sa_gym.data.dataset import SCHEMA_VERSION, DemoDataset, Episode, format_summary, load_dataset

__all__ = [
    "SCHEMA_VERSION",
    "DemoDataset",
    "DemonstrationRecorder",
    "Episode",
    "collect_demonstrations",
    "collect_excavator_demos",
    "collect_paper_dataset",
    "format_summary",
    "from_minari",
    "load_dataset",
    "to_minari",
]


def __getattr__(name):  # lazy: recording and collection import gymnasium and the operators
    if name in ("collect_demonstrations", "collect_excavator_demos", "collect_paper_dataset"):
        from sa_gym.data import collect

        return getattr(collect, name)
    if name == "DemonstrationRecorder":
        from sa_gym.data.recorder import DemonstrationRecorder

        return DemonstrationRecorder
    if name in ("to_minari", "from_minari"):
        from sa_gym.data import minari_io

        return getattr(minari_io, name)
    raise AttributeError(f"module 'sa_gym.data' has no attribute {name!r}")
