"""The studies: Gao et al. 2016 Tables 1-3 and Fig. 2 (:mod:`.paper_tables`), the excavator
paper's segmentation figures (:mod:`.segmentation`), the assistance evaluation
(:mod:`.assistance`) and the Fig. 8 guidance study (:mod:`.guidance`), run from
``sa-gym evaluate`` / ``sa-gym assist-eval``. Every study's settings are a
:class:`~sa_gym.evaluation.presets.StudyConfig` with the sizes full / quick / tiny
(:mod:`.presets`); the statistics are in :mod:`.stats`.

Names are imported lazily (on first access) so that the command line starts fast: the
protocols pull in scikit-learn and matplotlib.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "PAPER_DATASET": "paper_tables",
    "PAPER_TABLE1": "paper_tables",
    "PAPER_TABLE2": "paper_tables",
    "PAPER_TABLE3": "paper_tables",
    "EvalConfig": "paper_tables",
    "fig2": "paper_tables",
    "run_all": "paper_tables",
    "split_trajectories": "paper_tables",
    "table1": "paper_tables",
    "table2": "paper_tables",
    "table3": "paper_tables",
    "evaluate_segmentation": "segmentation",
    "SegmentationConfig": "segmentation",
    "guidance_study": "guidance",
    "GuidanceConfig": "guidance",
    "AssistEvalConfig": "assistance",
    "evaluate_assistance": "assistance",
    "SIZES": "presets",
    "StudyConfig": "presets",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sa_gym.evaluation' has no attribute {name!r}")
    return getattr(importlib.import_module(f"sa_gym.evaluation.{module}"), name)


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])
