"""Every environment id the package registers, in one table.

``gym.make("sa_gym/IndoorTeleop-v0")`` works after ``import sa_gym``; the module-qualified
form ``gym.make("sa_gym:sa_gym/IndoorTeleop-v0")`` imports the package itself.
"""

from __future__ import annotations

import gymnasium as gym

_INDOOR = "sa_gym.envs.indoor.env:IndoorTeleopEnv"
#: entry point -> native vector env (``gym.make_vec(id, num_envs=N, vectorization_mode="vector_entry_point")``)
_VECTOR = {
    _INDOOR: "sa_gym.envs.indoor.vector:IndoorTeleopVectorEnv",
    "sa_gym.envs.excavator.env:ExcavatorTruckLoadingEnv": "sa_gym.envs.excavator.vector:ExcavatorTruckLoadingVectorEnv",
}

#: id -> (entry point, max_episode_steps, default kwargs)
_SPECS: dict[str, tuple[str, int, dict]] = {
    # Indoor teleoperation (Gao et al. 2016). 600 steps = 60 s at the default 10 Hz.
    "sa_gym/IndoorTeleop-v0": (_INDOOR, 600, {"scenario": "office", "task": None}),
    "sa_gym/DoorwayCrossing-v0": (_INDOOR, 600, {"scenario": "office", "task": "DC"}),
    "sa_gym/ObjectInspection-v0": (_INDOOR, 600, {"scenario": "office", "task": "OI"}),
    "sa_gym/WallFollowing-v0": (_INDOOR, 600, {"scenario": "office", "task": "WF"}),
    "sa_gym/ObjectBypass-v0": (_INDOOR, 600, {"scenario": "office", "task": "OB"}),
    "sa_gym/WallInspection-v0": (_INDOOR, 600, {"scenario": "cluttered", "task": "WI"}),
    "sa_gym/RobotDocking-v0": (_INDOOR, 600, {"scenario": "cluttered", "task": "RD"}),
    "sa_gym/GapCrossing-v0": (_INDOOR, 600, {"scenario": "cluttered", "task": "GC"}),
    # --- excavator (VGP-NBC paper) ---
    # Truck loading with a 1/14-scale excavator. 3000 steps = 300 s at the default 10 Hz.
    "sa_gym/ExcavatorTruckLoading-v0": (
        "sa_gym.envs.excavator.env:ExcavatorTruckLoadingEnv", 3000, {"n_cycles": 2},
    ),
    # --- end excavator ---
}

ENV_IDS: tuple[str, ...] = tuple(_SPECS)


def register_envs() -> None:
    """Register every id in :data:`ENV_IDS` (idempotent)."""
    for env_id, (entry_point, max_steps, kwargs) in _SPECS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=entry_point,
            max_episode_steps=max_steps,
            kwargs=dict(kwargs),
            vector_entry_point=_VECTOR[entry_point],
        )
