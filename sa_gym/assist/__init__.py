"""Assistance from learnt task models: online task recognition over candidate semantic
components (:class:`TaskRecognizer`, Gao et al. 2016 Sec. 3.4), the excavator task structure
learned from segmented demonstrations (:class:`TaskStructure`; the segmenter settings and
builders in :mod:`sa_gym.assist.segmentation`), arbitration and autonomy."""

from sa_gym.assist.recognition import BatchRecognition, Recognition, TaskRecognizer

__all__ = ["BatchRecognition", "Recognition", "TaskRecognizer"]

from sa_gym.assist.task_structure import FlashCard, TaskStructure  # noqa: E402

__all__ += ["FlashCard", "TaskStructure"]
