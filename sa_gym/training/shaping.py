"""Potential-based reward shaping for training (Ng, Harada, Russell 1999).

``F(s, s') = gamma * Phi(s') - Phi(s)`` added to the env reward leaves the optimal policies
unchanged (Ng et al. 1999, Theorem 1) when ``gamma`` is the learner's discount; with
``Phi(terminal) = 0`` the shaped return of an episode differs from the env's by
``sum_t gamma^t F_t = gamma^T Phi(s_T) - Phi(s_0)`` (telescoping; tested). The term is added to
``info["reward_terms"]["shaping"]`` so that ``reward == sum(reward_terms)`` still holds.

Why: with the excavator's own rewards PPO learns to keep the levers still within 1e5-1e6
steps (collision, spill and control penalties outweigh the dig reward random digging finds);
the phase potential rewards each step through the loading cycle. It reads the ground-truth
phase and key pose from ``info`` -- the *reward* may use privileged information, the
observation never does (the agent still sees no target pose unless a hint gives it).
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

#: the excavator's phase indices (PHASES order: dig, lift, swing_to_truck, dump, swing_back,
#: lower) -> position in the cycle, which starts at ``lower`` above the pile
_CYCLE_POSITION = {5: 0, 0: 1, 1: 2, 2: 3, 3: 4, 4: 5}


class PhaseProgressShaping(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Excavator shaping potential ``Phi = 6 * cycle + position(phase) + exp(-|q - q*| / scale)``.

    ``position`` counts the phases from ``lower`` (0) to ``swing_back`` (5) and ``q*`` is the
    phase's target key pose (``info["target_joint_pos"]``, rad): every phase reached is worth
    1, approaching its key pose up to 1 more; falling back (e.g. spilling the bucket) costs
    what was gained. ``weight`` scales ``F``.

    Args:
        env: an excavator env (``info`` with ``phase_index``, ``cycle``, ``target_joint_pos``).
        gamma: the learner's discount (the policy invariance needs the same value).
        scale: joint-space distance (rad) of the closeness term.
        weight: multiplier of ``F`` (> 0).
    """

    def __init__(self, env: gym.Env, gamma: float = 0.99, scale: float = 0.3, weight: float = 1.0):
        gym.utils.RecordConstructorArgs.__init__(self, gamma=gamma, scale=scale, weight=weight)
        gym.Wrapper.__init__(self, env)
        for name, value, ok in (("gamma", gamma, 0 < gamma <= 1), ("scale", scale, scale > 0),
                                ("weight", weight, weight > 0)):
            if not (math.isfinite(value) and ok):
                raise ValueError(f"{name}={value!r} is out of range (gamma in (0, 1], scale > 0, weight > 0)")
        self.gamma, self.scale, self.weight = float(gamma), float(scale), float(weight)
        self._phi = 0.0

    def potential(self, obs, info) -> float:
        """``Phi(s)`` of an observation and its ``info``."""
        try:
            phase, cycle, target = int(info["phase_index"]), int(info["cycle"]), info["target_joint_pos"]
        except KeyError as exc:
            raise ValueError(f"PhaseProgressShaping needs the excavator info key {exc.args[0]!r}") from None
        d = float(np.linalg.norm(np.asarray(obs["joint_pos"], np.float64) - np.asarray(target, np.float64)))
        return 6.0 * cycle + _CYCLE_POSITION[phase] + math.exp(-d / self.scale)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._phi = self.potential(obs, info)
        return obs, info

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        phi = 0.0 if terminated else self.potential(obs, info)
        f = self.weight * (self.gamma * phi - self._phi)
        self._phi = phi
        info = dict(info)
        info["reward_terms"] = {**info.get("reward_terms", {}), "shaping": f}
        return obs, float(reward) + f, terminated, truncated, info


#: recipe ``reward_shaping`` name -> wrapper class (``gamma`` is passed from the recipe)
REWARD_SHAPINGS = {"phase_progress": PhaseProgressShaping}
