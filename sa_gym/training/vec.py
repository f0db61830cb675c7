"""A Stable-Baselines3 ``VecEnv`` over a native gymnasium vector env.

``NativeVecEnv(gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point"))``
trains with ``PPO("MultiInputPolicy", venv)`` like a ``DummyVecEnv`` of ``n`` ``gym.make``
envs, and gives the same observations, rewards, dones, ``terminal_observation`` and
``TimeLimit.truncated`` with the same seeds (env ``i`` seeded ``seed + i`` by ``seed()``, later
resets continuing its stream).

SB3 resets a finished env in the same step (the returned observation is the next episode's
first, the last one is ``infos[i]["terminal_observation"]``); the native env resets on the
next step. The adapter bridges the two with one masked reset of the finished envs
(``reset(options={"reset_mask": done})``), so the native env never autoresets on its own.

Per-env info dicts are what SB3 reads: ``TimeLimit.truncated``, ``terminal_observation`` and
the keys of ``info_keys`` (default ``("success",)``, what ``VecMonitor(info_keywords=...)``
copies into the episode records). The whole vector-form info of the last step stays in
:attr:`NativeVecEnv.vector_info` (and of the last resets in :attr:`NativeVecEnv.reset_vector_info`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import dataclasses
import time

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from sa_gym.envs._vector import _available_cores, info_row


class NativeVecEnv(VecEnv):
    """SB3's ``VecEnv`` interface over a native (``vector_entry_point``) gymnasium vector env.

    Args:
        venv: the vector env (``gym.make_vec(..., vectorization_mode="vector_entry_point")``)
            with next-step autoreset and ``options["reset_mask"]`` support.
        info_keys: the vector info keys copied into each env's info dict (``None``: all of
            them, as ``DummyVecEnv`` gives; slower).
    """

    def __init__(self, venv: gym.vector.VectorEnv, info_keys: Sequence[str] | None = ("success",)):
        if not isinstance(venv, gym.vector.VectorEnv):
            raise TypeError(f"venv={venv!r} must be a gymnasium.vector.VectorEnv (gym.make_vec(..., "
                            "vectorization_mode='vector_entry_point'))")
        if info_keys is not None and (isinstance(info_keys, str) or not all(isinstance(k, str) for k in info_keys)):
            raise TypeError(f"info_keys={info_keys!r} must be a sequence of info key strings or None")
        self.venv = venv
        self.info_keys = None if info_keys is None else tuple(info_keys)
        self.render_mode = venv.render_mode
        super().__init__(venv.num_envs, venv.single_observation_space, venv.single_action_space)
        self._actions: np.ndarray | None = None
        self._single_specs()
        #: the float64 rewards of the last step (the returned ones are float32, as DummyVecEnv's)
        self.last_rewards = np.zeros(self.num_envs)
        self.vector_info: dict[str, Any] = {}
        self.reset_vector_info: dict[str, Any] = {}

    # ------------------------------------------------------------------------------------
    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and all(o == self._options[0] for o in self._options) else None
        if any(self._options) and options is None:
            raise ValueError(f"NativeVecEnv.reset: per-env reset options {self._options} differ; the native env "
                             "takes one options dict for all envs")
        obs, info = self.venv.reset(seed=seeds, options=options or None)
        self.reset_vector_info = info
        self.reset_infos = [info_row(info, i, self.info_keys) for i in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return obs

    def _single_specs(self) -> None:
        """Give the batch's envs the spec ``gym.make`` gives one env (``get_attr("spec")``, as
        on a ``DummyVecEnv``): the id's, with the vector env's episode limit and the single
        env's keyword arguments."""
        spec = getattr(self.venv, "spec", None)
        envs = getattr(self.venv.unwrapped, "envs", ())
        if spec is None or not envs:
            return
        limit = getattr(self.venv.unwrapped, "max_episode_steps", spec.max_episode_steps)
        kwargs = {k: v for k, v in spec.kwargs.items()
                  if k not in ("max_episode_steps", "num_envs", "vectorization_mode", "num_threads")}
        single = dataclasses.replace(spec, max_episode_steps=limit, kwargs=kwargs)
        for env in envs:
            if env.spec is None:
                env.spec = single

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self):
        obs, rewards, terminated, truncated, info = self.venv.step(self._actions)
        self.vector_info = info
        dones = terminated | truncated
        infos = [info_row(info, i, self.info_keys) for i in range(self.num_envs)]
        for i in range(self.num_envs):
            infos[i]["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        if dones.any():
            done_ids = np.flatnonzero(dones)
            for i in done_ids:
                infos[i]["terminal_observation"] = {k: v[i].copy() for k, v in obs.items()}
            new, reset_info = self.venv.reset(options={"reset_mask": dones})
            self.reset_vector_info = reset_info
            for k in obs:
                obs[k][done_ids] = new[k][done_ids]
            for i in done_ids:
                self.reset_infos[i] = info_row(reset_info, i, self.info_keys)
        self.last_rewards = rewards
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self.venv.close()

    # ------------------------------------------------------------------------------------
    def _targets(self, indices: VecEnvIndices) -> list:
        envs = self.venv.unwrapped.envs
        return [envs[i] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(env, attr_name) for env in self._targets(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._targets(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in self._targets(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames = self.venv.render()
        return [None] * self.num_envs if frames is None else list(frames)


class NativeVecMonitor(VecMonitor):
    """``VecMonitor`` over a :class:`NativeVecEnv` that records each episode exactly as SB3's
    ``Monitor`` does around each env of a ``DummyVecEnv``: the return is the Python sum of the
    env's float64 rewards rounded to 6 decimals (``VecMonitor`` sums the float32 rewards), so
    ``info["episode"]`` -- and what PPO logs from it -- is the same on both backends.

    Args:
        venv: the :class:`NativeVecEnv`.
        info_keywords: info keys copied into the episode records (``Monitor``'s argument).
    """

    def __init__(self, venv: NativeVecEnv, info_keywords: tuple[str, ...] = ()):
        if not isinstance(venv, NativeVecEnv):
            raise TypeError(f"NativeVecMonitor wraps a NativeVecEnv, got {type(venv).__name__}")
        super().__init__(venv, info_keywords=info_keywords)
        self._episode_rewards: list[list[float]] = [[] for _ in range(self.num_envs)]

    def reset(self):
        obs = super().reset()
        self._episode_rewards = [[] for _ in range(self.num_envs)]
        return obs

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        raw = self.venv.last_rewards
        new_infos = list(infos)
        for i in range(self.num_envs):
            self._episode_rewards[i].append(float(raw[i]))
            if not dones[i]:
                continue
            ep = self._episode_rewards[i]
            record = {"r": round(sum(ep), 6), "l": len(ep), "t": round(time.time() - self.t_start, 6)}
            for key in self.info_keywords:
                record[key] = infos[i][key]
            info = dict(infos[i])
            info["episode"] = record
            new_infos[i] = info
            self.episode_count += 1
            self._episode_rewards[i] = []
            if self.results_writer:
                self.results_writer.write_row(record)
        return obs, rewards, dones, new_infos


def bench_ppo(env_id: str = "sa_gym/ExcavatorTruckLoading-v0", n_envs: int = 8, n_steps: int = 128,
              rounds: int = 3, seed: int = 0, max_episode_steps: int | None = 300):
    """PPO training steps/s on the native backend vs ``DummyVecEnv`` (``n_envs`` envs each),
    alternating one rollout + update (``n_envs * n_steps`` steps, 10 epochs of batches of 256,
    a 64x64 MLP, one torch thread) per backend per round; the median ratio over ``rounds``.
    A third model trains on a :class:`FreeVecEnv` in the same rounds: PPO's own cost, whose
    rate over ``DummyVecEnv``'s is the ceiling of any backend (no env, no monitor). A fourth
    trains on a :class:`FloorVecEnv`: PPO plus the native env's MuJoCo calls and nothing else,
    on the native backend's threads, the ceiling of the native backend with its physics as it is.

    Returns a :class:`~sa_gym.bench.vector.RatioRow` (target >= 1.5x; ``ceiling``: the
    :class:`FreeVecEnv`'s, ``ceiling_threads``: the :class:`FloorVecEnv`'s).
    """
    import statistics
    import time

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import Logger

    from sa_gym.bench.vector import RatioRow
    from sa_gym.training.envs import make_vec_env

    if rounds < 3:
        raise ValueError(f"rounds={rounds!r}: medians need at least 3 alternations")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        models = {}
        episode_steps = max_episode_steps or gym.spec(env_id).max_episode_steps or 1000
        for backend in ("native", "dummy", "free", "floor"):
            if backend in ("free", "floor"):
                probe = make_vec_env(env_id, n_envs, seed, vec_env="native", max_episode_steps=max_episode_steps)
                threads = probe.venv.venv.unwrapped.num_threads  # the native backend's (make_vec_env: 1)
                venv = (FreeVecEnv(probe, episode_steps) if backend == "free"
                        else FloorVecEnv(probe, episode_steps, env_id, num_threads=threads, seed=seed))
                probe.close()
            else:
                venv = make_vec_env(env_id, n_envs, seed, vec_env=backend, max_episode_steps=max_episode_steps)
            models[backend] = PPO("MultiInputPolicy", venv, n_steps=n_steps, batch_size=256, n_epochs=10,
                                  policy_kwargs={"net_arch": [64, 64]}, seed=seed, device="cpu")
            # a logger that writes nothing: SB3's default one makes an SB3-<time> folder in the temp dir
            models[backend].set_logger(Logger(folder=None, output_formats=[]))
        batch = n_envs * n_steps
        rates = []
        for _ in range(rounds):
            rate = {}
            for backend, model in models.items():
                t0 = time.perf_counter()
                model.learn(total_timesteps=batch, reset_num_timesteps=False)
                rate[backend] = batch / (time.perf_counter() - t0)
            rates.append(rate)
        for model in models.values():
            model.env.close()
    finally:
        torch.set_num_threads(threads)
    return RatioRow(f"PPO steps/s, native / DummyVecEnv, n_envs={n_envs} ({env_id})",
                    statistics.median(r["native"] for r in rates), statistics.median(r["dummy"] for r in rates),
                    statistics.median(r["native"] / r["dummy"] for r in rates), 1.5, rounds,
                    statistics.median(r["free"] / r["dummy"] for r in rates),
                    statistics.median(r["floor"] / r["dummy"] for r in rates))


class FreeVecEnv(VecEnv):
    """An SB3 ``VecEnv`` that costs nothing: the spaces and first observation of ``venv``,
    returned again at every step with reward 0, and every env done after ``episode_steps``
    steps. PPO on it measures PPO's own cost, the ceiling of any env backend
    (:func:`bench_ppo`)."""

    def __init__(self, venv: VecEnv, episode_steps: int):
        if isinstance(episode_steps, bool) or not isinstance(episode_steps, (int, np.integer)) or episode_steps < 1:
            raise ValueError(f"episode_steps={episode_steps!r} must be a positive int: the steps after which "
                             "every env's episode ends")
        super().__init__(venv.num_envs, venv.observation_space, venv.action_space)
        first = venv.reset()
        self._obs = {k: v.copy() for k, v in first.items()} if isinstance(first, dict) else first.copy()
        self._episode_steps, self._t = int(episode_steps), 0
        self._rewards = np.zeros(self.num_envs, np.float32)

    def _observation(self):
        return {k: v.copy() for k, v in self._obs.items()} if isinstance(self._obs, dict) else self._obs.copy()

    def reset(self):
        self._t = 0
        return self._observation()

    def step_async(self, actions) -> None:
        pass

    def step_wait(self):
        self._t += 1
        done = self._t % self._episode_steps == 0
        obs = self._observation()
        infos = [{} for _ in range(self.num_envs)]
        if done:  # truncated episodes, with the terminal observation PPO bootstraps from
            for i, info in enumerate(infos):
                info["TimeLimit.truncated"] = True
                info["terminal_observation"] = ({k: v[i] for k, v in obs.items()} if isinstance(obs, dict)
                                                else obs[i])
        return obs, self._rewards.copy(), np.full(self.num_envs, done), infos

    def close(self) -> None:
        pass

    def get_attr(self, attr_name, indices=None):
        return [None] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        pass

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        return [None] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))


class FloorVecEnv(FreeVecEnv):
    """:class:`FreeVecEnv` plus the MuJoCo calls of a native vector env of ``env_id`` (as many
    envs, on ``num_threads`` threads) at every step, made as the native env makes them and
    nothing else (:class:`sa_gym.bench.vector._BatchFloorRunner`: random commands, the start
    states restored every 50 steps). PPO on it measures PPO plus the native env's physics: the
    ceiling of the native backend with no Python in the env (:func:`bench_ppo`)."""

    def __init__(self, venv: VecEnv, episode_steps: int, env_id: str, num_threads: int | None = None,
                 seed: int = 0):
        from sa_gym.bench.vector import _BatchFloorRunner

        super().__init__(venv, episode_steps)
        self.floor = _BatchFloorRunner(env_id, self.num_envs, num_threads, seed)

    def step_wait(self):
        self.floor.step()
        return super().step_wait()

    def close(self) -> None:
        self.floor.close()


def vector_results(seconds: float = 0.5, rounds: int = 3, num_envs: int = 16, ppo: bool = True,
                   scaling: tuple[int, ...] = (1, 4, 16, 64), progress: bool = True,
                   assistance: bool = True) -> dict[str, Any]:
    """The native vector env benchmarks (``sa-gym bench --vector``): the ratio figures with their
    ceilings (:func:`sa_gym.bench.vector.bench_vector`, :func:`sa_gym.bench.vector.bench_vector_assistance`
    with the default recogniser, and :func:`bench_ppo`), the scaling table and the physics +
    laser floor, as a JSON-ready dict (``figures``: the :class:`~sa_gym.bench.vector.RatioRow`
    fields; ``scaling``: ``num_envs``, ``threads``, ``env_steps_per_s``; ``floor_us``;
    ``floor_threads_us``: the same for ``num_envs`` envs made as the native env makes them on its
    ``threads``; ``settings``). :func:`format_vector_results` prints it."""
    from sa_gym.bench.vector import bench_scaling, bench_vector, physics_floor

    def say(msg: str) -> None:
        if progress:
            print(f"[bench] {msg}", flush=True)

    rows = bench_vector(num_envs, seconds=seconds, rounds=rounds, progress=say)
    if assistance:
        from sa_gym.bench.vector import bench_vector_assistance
        from sa_gym.training.envs import default_recognizer

        say("assistance: VectorAssistance vs bare (fitting the default recogniser first)")
        recognizer = default_recognizer()
        for kwargs in ({}, {"recognize_every": 3, "max_candidates": 8}):
            rows.append(bench_vector_assistance(recognizer, num_envs, seconds=seconds, rounds=rounds, **kwargs))
    if ppo:
        say("PPO: native vs DummyVecEnv")
        rows.append(bench_ppo(rounds=rounds))
    say("scaling")
    floor = physics_floor()
    floor_threads = physics_floor(num_envs=num_envs)
    table = bench_scaling(scaling, seconds=seconds * 0.6, rounds=rounds)
    floor = min(floor, physics_floor())
    floor_threads = min(floor_threads, physics_floor(num_envs=num_envs))
    return {
        "figures": [dataclasses.asdict(r) for r in rows],
        "scaling": [{"num_envs": n, "threads": t, "env_steps_per_s": rate} for n, t, rate in table],
        "floor_us": floor,
        "floor_threads_us": floor_threads,
        "threads": min(_available_cores(), num_envs),
        "settings": {"seconds": seconds, "rounds": rounds, "num_envs": num_envs, "ppo": ppo,
                     "assistance": assistance, "scaling": list(scaling)},
    }


def format_vector_results(results: dict[str, Any]) -> str:
    """:func:`vector_results` as one Markdown report."""
    from sa_gym.bench.vector import RatioRow, format_ratios, format_scaling

    floor = results["floor_us"]
    table = [(r["num_envs"], r["threads"], r["env_steps_per_s"]) for r in results["scaling"]]
    return "\n\n".join([
        format_ratios([RatioRow(**r) for r in results["figures"]]),
        "The last two columns are the ceilings of a figure, measured in the same alternations against the "
        "same reference. On one thread: for the env figures the MuJoCo calls of an env-step alone (physics "
        "substeps, and the laser indoors); for the assistance figures the bare env plus the one batched "
        "recognition call per recognising step (the classifier's kernel and matrix products); for PPO, PPO "
        "on an env that costs nothing (FreeVecEnv) against DummyVecEnv. On its threads (the native env "
        "figures, one thread per core): the same MuJoCo calls made as the native env makes them (one "
        "mujoco.batch call per substep for all envs, indoors the laser of all envs in one more), nothing between "
        "them; for PPO, PPO on an env of those calls alone (FloorVecEnv). A target above a ceiling is out of reach of any Python around these calls: the numerical "
        "work itself has to shrink, or run on more cores. One at or above it is not ruled out; the floor's "
        "own loop costs a few per cent.",
        "Native IndoorTeleop, env-steps/s by N and threads (medians):\n\n" + format_scaling(table, floor),
        f"Machine limit for this work: {floor:,.0f} us per env-step of physics (substeps) plus the laser "
        f"(one mj_multiRay) alone on one thread, no Python around them = {1e6 / floor:,.0f} env-steps/s per "
        "thread; the last column is the implementation's us/env-step over it (measured before and after the "
        "table, the smaller kept; a shared machine's load moves all of them)."
        + (f" Made as the native env makes them for {results['settings']['num_envs']} envs on its "
           f"{results['threads']} threads: {results['floor_threads_us']:,.1f} us per env-step = "
           f"{1e6 / results['floor_threads_us']:,.0f} env-steps/s." if "floor_threads_us" in results else ""),
    ])


def vector_report(seconds: float = 0.5, rounds: int = 3, num_envs: int = 16, ppo: bool = True,
                  scaling: tuple[int, ...] = (1, 4, 16, 64), progress: bool = True, assistance: bool = True) -> str:
    """:func:`vector_results` as one Markdown report (``scripts/bench_envs.py --vector``)."""
    return format_vector_results(vector_results(seconds, rounds, num_envs, ppo, scaling, progress, assistance))


__all__ = ["FloorVecEnv", "FreeVecEnv", "NativeVecEnv", "NativeVecMonitor", "bench_ppo", "format_vector_results",
           "vector_report", "vector_results"]
