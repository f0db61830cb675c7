"""Excavator truck loading (the VGP-NBC paper's task): ``sa_gym/ExcavatorTruckLoading-v0``.

Modules: :mod:`.model` (geometry, kinematics, cylinders, MjSpec builder), :mod:`.soil`
(analytic soil), :mod:`.phases` (ground-truth phases and key poses), :mod:`.counters`
(completion time, actions, erroneous actions) and :mod:`.env` (``ExcavatorTruckLoadingEnv``).
Nothing is imported here, so the pure modules load without gymnasium.
"""
