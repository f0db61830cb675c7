"""`IntentObservation`: put the operator's hidden intent into the observation.

Environments keep the ground-truth intent in ``info`` only (operators read it there; learners
must not). An RL agent that *plays the human* needs it as input: this wrapper adds it.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sa_gym.envs._contract import check_action
from sa_gym.envs._vector import info_row


class IntentObservation(gym.ObservationWrapper, gym.utils.RecordConstructorArgs):
    """Add the hidden intent of ``info`` to a flat ``Dict`` observation (or wrap a ``Box``).

    The env declares its intent (``env.unwrapped.intent_spaces(target_range)`` and
    ``encode_intent(info, target_range)``). Indoor envs (``info["intent"]``): ``intent_task``
    (one-hot over the seven task types, order :data:`~sa_gym.envs.indoor.tasks.TASK_CODES`) and
    ``intent_target`` (the target point in the robot frame, m, clipped to
    ``[-target_range, target_range]``). Excavator envs (``info["target_pose"]`` and
    ``info["phase_index"]``): ``intent_phase`` (one-hot over the six phases) and
    ``intent_target`` (the key pose the phase heads for).

    A ``Box`` observation becomes ``{"observation": box, ...}``. A key that already exists
    raises ``ValueError`` naming it. The observation is updated from the ``info`` of the same
    ``reset``/``step`` call. A received action that is not an array of real numbers of the
    action space's shape or holds NaN or inf raises ``TypeError`` / ``ValueError`` here.
    """

    def __init__(self, env: gym.Env, target_range: float = 20.0):
        gym.utils.RecordConstructorArgs.__init__(self, target_range=target_range)
        gym.ObservationWrapper.__init__(self, env)
        if not target_range > 0:
            raise ValueError(f"target_range={target_range!r} must be > 0 (metres)")
        self.target_range = float(target_range)
        base = env.observation_space
        if isinstance(base, spaces.Dict):
            entries = dict(base.spaces)
            self._wrap_box = False
        elif isinstance(base, spaces.Box):
            entries = {"observation": base}
            self._wrap_box = True
        else:
            raise TypeError(f"IntentObservation needs a Dict or Box observation space, got {type(base).__name__}")
        self._source = env.unwrapped
        if not (callable(getattr(self._source, "intent_spaces", None))
                and callable(getattr(self._source, "encode_intent", None))):
            raise TypeError(f"IntentObservation knows the intent of envs that declare it (intent_spaces(target_range) "
                            f"and encode_intent(info, target_range), as the sa_gym envs do); "
                            f"{type(self._source).__name__} does not")
        extra = dict(self._source.intent_spaces(self.target_range))
        for key in extra:
            if key in entries:
                raise ValueError(f"observation key {key!r} already exists; IntentObservation would overwrite it")
        entries.update(extra)
        self.observation_space = spaces.Dict(entries)
        self._intent: dict[str, np.ndarray] = {k: np.zeros(s.shape, np.float32) for k, s in extra.items()}
        self._box_actions = isinstance(env.action_space, spaces.Box)

    def _encode(self, info: dict) -> None:
        self._intent = self._source.encode_intent(info, self.target_range)

    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._encode(info)
        return self.observation(obs), info

    def step(self, action):
        if self._box_actions:
            check_action(action, self.action_space, "IntentObservation")  # the action itself is passed on
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._encode(info)
        return self.observation(obs), reward, terminated, truncated, info

    def observation(self, observation):
        out = {"observation": observation} if self._wrap_box else dict(observation)
        out.update(self._intent)
        return out



class VectorIntentObservation(gym.vector.VectorWrapper):
    """:class:`IntentObservation` for every env of a native vector env.

    Env ``i``'s observation gains exactly what ``IntentObservation(gym.make(id))`` adds: the
    env class's own ``encode_intent`` of env ``i``'s info (:func:`~sa_gym.envs._vector.info_row`)
    of the same ``reset``/``step`` call (on a masked reset: of the reset envs; the others keep
    their intent). The observation must be a ``Dict`` (the sa_gym envs' are).

    Args:
        env: a native sa_gym vector env (``gym.make_vec(id, vectorization_mode="vector_entry_point")``,
            possibly wrapped).
        target_range: as :class:`IntentObservation`.
    """

    def __init__(self, env: gym.vector.VectorEnv, target_range: float = 20.0):
        from gymnasium.vector.utils import batch_space

        super().__init__(env)
        if not target_range > 0:
            raise ValueError(f"target_range={target_range!r} must be > 0 (metres)")
        self.target_range = float(target_range)
        envs = getattr(env.unwrapped, "envs", None)
        if not envs:
            raise TypeError(f"VectorIntentObservation needs a native sa_gym vector env (its envs declare the "
                            f"intent); {type(env.unwrapped).__name__} has no envs")
        self._source = envs[0]
        base = env.single_observation_space
        if not isinstance(base, spaces.Dict):
            raise TypeError(f"VectorIntentObservation needs a Dict observation space, got {type(base).__name__}")
        extra = dict(self._source.intent_spaces(self.target_range))
        for key in extra:
            if key in base.spaces:
                raise ValueError(f"observation key {key!r} already exists; VectorIntentObservation would "
                                 "overwrite it")
        self.single_observation_space = spaces.Dict({**base.spaces, **extra})
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._intent = {k: np.zeros((self.num_envs, *s.shape), np.float32) for k, s in extra.items()}

    def _encode(self, info: dict, ids) -> None:
        for i in ids:
            for k, v in self._source.encode_intent(info_row(info, int(i)), self.target_range).items():
                self._intent[k][i] = v

    def _observation(self, obs: dict) -> dict:
        out = dict(obs)
        out.update({k: v.copy() for k, v in self._intent.items()})
        return out

    def reset(self, *, seed=None, options=None):
        mask = None if options is None else options.get("reset_mask")
        obs, info = self.env.reset(seed=seed, options=options)
        self._encode(info, range(self.num_envs) if mask is None else np.flatnonzero(mask))
        return self._observation(obs), info

    def step(self, actions):
        obs, rewards, terminated, truncated, info = self.env.step(actions)
        self._encode(info, range(self.num_envs))
        return self._observation(obs), rewards, terminated, truncated, info
