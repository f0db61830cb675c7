"""Gymnasium wrappers: teleoperation channel, recording, assistance, hints (one job each)."""

from sa_gym.wrappers.intent import IntentObservation, VectorIntentObservation
from sa_gym.wrappers.latency import CommandLatency, ObservationDelay
from sa_gym.data.recorder import TELEMETRY_KEYS, DemonstrationRecorder  # lives with the datasets
from sa_gym.wrappers.hint import SubgoalHintWrapper

__all__ = [
    "CommandLatency",
    "DemonstrationRecorder",
    "IntentObservation",
    "ObservationDelay",
    "TELEMETRY_KEYS",
    "SubgoalHintWrapper",
    "VectorIntentObservation",
]

from sa_gym.wrappers.assistance import AssistanceWrapper  # noqa: E402

__all__ += ["AssistanceWrapper"]

