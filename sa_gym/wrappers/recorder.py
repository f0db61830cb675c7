"""The recorder lives with the datasets, in :mod:`sa_gym.data.recorder`; this module keeps the
``sa_gym.wrappers.recorder`` import path (and pickles that name it) working."""

from sa_gym.data.recorder import DEFAULT_EXTRA_INFO_KEYS, TELEMETRY_KEYS, DemonstrationRecorder

__all__ = ["DEFAULT_EXTRA_INFO_KEYS", "DemonstrationRecorder", "TELEMETRY_KEYS"]
