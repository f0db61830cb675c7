"""The paper protocols: Gao et al. 2016 Tables 1-3 and Fig. 2 (:mod:`.paper_tables`), run from
``sa-gym evaluate`` (:mod:`.cli`)."""

from sa_gym.evaluation.paper_tables import (
    PAPER_DATASET,
    PAPER_TABLE1,
    PAPER_TABLE2,
    PAPER_TABLE3,
    EvalConfig,
    fig2,
    run_all,
    split_trajectories,
    table1,
    table2,
    table3,
)

__all__ = [
    "PAPER_DATASET",
    "PAPER_TABLE1",
    "PAPER_TABLE2",
    "PAPER_TABLE3",
    "EvalConfig",
    "fig2",
    "run_all",
    "split_trajectories",
    "table1",
    "table2",
    "table3",
]

from sa_gym.evaluation.segmentation import evaluate_segmentation  # noqa: E402

__all__ += ["evaluate_segmentation"]
