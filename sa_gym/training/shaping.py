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

from sa_gym.envs._vector import info_row, merge_infos

#: the excavator's phase indices (PHASES order: dig, lift, swing_to_truck, dump, swing_back,
#: lower) -> position in the cycle, which starts at ``lower`` above the pile
_CYCLE_POSITION = {5: 0, 0: 1, 1: 2, 2: 3, 3: 4, 4: 5}


def phase_potential(obs, info, scale: float) -> float:
    """:class:`PhaseProgressShaping`'s ``Phi(s)`` of an excavator observation and its ``info``."""
    try:
        phase, cycle, target = int(info["phase_index"]), int(info["cycle"]), info["target_joint_pos"]
    except KeyError as exc:
        raise ValueError(f"PhaseProgressShaping needs the excavator info key {exc.args[0]!r}") from None
    d = float(np.linalg.norm(np.asarray(obs["joint_pos"], np.float64) - np.asarray(target, np.float64)))
    return 6.0 * cycle + _CYCLE_POSITION[phase] + math.exp(-d / scale)


def _check_shaping(gamma: float, scale: float, weight: float) -> None:
    for name, value, ok in (("gamma", gamma, 0 < gamma <= 1), ("scale", scale, scale > 0),
                            ("weight", weight, weight > 0)):
        if not (math.isfinite(value) and ok):
            raise ValueError(f"{name}={value!r} is out of range (gamma in (0, 1], scale > 0, weight > 0)")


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
        _check_shaping(gamma, scale, weight)
        self.gamma, self.scale, self.weight = float(gamma), float(scale), float(weight)
        self._phi = 0.0

    def potential(self, obs, info) -> float:
        """``Phi(s)`` of an observation and its ``info``."""
        return phase_potential(obs, info, self.scale)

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


class VectorPhaseProgressShaping(gym.vector.VectorWrapper):
    """:class:`PhaseProgressShaping` for every env of a native excavator vector env: env ``i``
    gets exactly the shaped reward and ``info["reward_terms"]["shaping"]`` that the single
    wrapper gives ``gym.make(id)`` (the same :func:`phase_potential` of env ``i``'s row). On
    the step after an episode ended (the vector env's next-step autoreset) the env's potential
    restarts from the new episode and its reward is left alone, as a reset of the single
    wrapper; a masked reset restarts the reset envs only."""

    def __init__(self, env: gym.vector.VectorEnv, gamma: float = 0.99, scale: float = 0.3, weight: float = 1.0):
        super().__init__(env)
        _check_shaping(gamma, scale, weight)
        self.gamma, self.scale, self.weight = float(gamma), float(scale), float(weight)
        self._phi = np.zeros(self.num_envs)
        self._autoreset = np.zeros(self.num_envs, np.bool_)

    def _potential(self, obs: dict, info: dict, i: int) -> float:
        row = info_row(info, i, ("phase_index", "cycle", "target_joint_pos"))
        return phase_potential({"joint_pos": obs["joint_pos"][i]}, row, self.scale)

    def reset(self, *, seed=None, options=None):
        mask = None if options is None else options.get("reset_mask")
        obs, info = self.env.reset(seed=seed, options=options)
        ids = range(self.num_envs) if mask is None else np.flatnonzero(mask)
        for i in ids:
            self._phi[i] = self._potential(obs, info, int(i))
            self._autoreset[i] = False
        return obs, info

    def step(self, actions):
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        rewards = np.array(rewards, dtype=np.float64)
        shaping = np.zeros(self.num_envs)
        stepped = ~self._autoreset  # the envs that stepped (the others were reset by the vector env)
        for i in range(self.num_envs):
            if self._autoreset[i]:  # the vector env reset env i in this step
                self._phi[i] = self._potential(obs, info, i)
                continue
            phi = 0.0 if terminated[i] else self._potential(obs, info, i)
            f = self.weight * (self.gamma * phi - self._phi[i])
            self._phi[i] = phi
            shaping[i] = f
            rewards[i] = float(rewards[i]) + f
        self._autoreset = terminated | truncated
        merge_infos(info, {"reward_terms": {"shaping": shaping, "_shaping": stepped.copy()},
                           "_reward_terms": stepped.copy()})
        return obs, rewards, terminated, truncated, info


#: recipe ``reward_shaping`` name -> wrapper class (``gamma`` is passed from the recipe)
REWARD_SHAPINGS = {"phase_progress": PhaseProgressShaping}
#: the same names -> their native vector env versions
VECTOR_REWARD_SHAPINGS = {"phase_progress": VectorPhaseProgressShaping}
