"""Gymnasium wrappers: teleoperation channel, recording, assistance, hints (one job each)."""

from sa_gym.wrappers.intent import IntentObservation
from sa_gym.wrappers.latency import CommandLatency, ObservationDelay
from sa_gym.wrappers.recorder import TELEMETRY_KEYS, DemonstrationRecorder, bench_recording
from sa_gym.wrappers.hint import SubgoalHintWrapper

__all__ = [
    "CommandLatency",
    "DemonstrationRecorder",
    "IntentObservation",
    "ObservationDelay",
    "TELEMETRY_KEYS",
    "bench_recording",
    "SubgoalHintWrapper",
]

from sa_gym.wrappers.assistance import AssistanceWrapper, bench_assistance  # noqa: E402

__all__ += ["AssistanceWrapper", "bench_assistance"]
