"""User studies: a protocol file, a per-participant runner (people or simulated participants)
and the report over all participants (``sa-gym study run`` / ``sa-gym study report``).

* :mod:`.protocol` -- the protocol file, its validation, the balanced Latin square of the
  condition order, the trial plan and seeds;
* :mod:`.runner` -- :func:`run_participant`: per trial the recorded dataset and the metrics,
  resumable, in one folder per participant;
* :mod:`.report` -- :func:`study_report`: summaries, Mann-Whitney and paired Wilcoxon tests,
  effect sizes, Fig. 8-style box plots, ``report.md`` + ``report.json``;
* :mod:`.tlx` -- the NASA-TLX questionnaire (raw TLX; a pygame window for people).
"""

from sa_gym.study.protocol import (
    Condition,
    Protocol,
    balanced_latin_square,
    condition_order,
    load_protocol,
    parse_protocol,
    participant_index,
    trial_plan,
    trial_seeds,
)

_LAZY = {"run_participant": "sa_gym.study.runner", "study_report": "sa_gym.study.report"}


def __getattr__(name: str):  # the runner and the report import on first use (scipy, gymnasium)
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sa_gym.study' has no attribute {name!r}")


__all__ = ["Condition", "Protocol", "balanced_latin_square", "condition_order", "load_protocol", "parse_protocol",
           "participant_index", "run_participant", "study_report", "trial_plan", "trial_seeds"]
