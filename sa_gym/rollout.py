"""Run episodes of any registered env with random actions or a scripted simulated operator
(``sa-gym rollout``): many seeded episodes and their summary table. One episode is
:func:`sa_gym.operators.base.play_episode`; :func:`sa_gym.operators.base.rollout` is one
episode with its summary dict."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import sa_gym  # noqa: F401  (registers the ids)


@dataclass(frozen=True)
class EpisodeResult:
    """Summary of one episode."""

    seed: int
    task: str
    steps: int
    ret: float
    success: bool
    collisions: int
    physics_error: bool


class _RandomActions:
    """The ``"random"`` policy as an operator: samples ``space``, seeded by ``reset(seed)``."""

    def __init__(self, space):
        self.space = space

    def reset(self, seed: int | None = None) -> None:
        self.space.seed(seed)

    def act(self, obs, info):
        return self.space.sample()


def run_rollouts(
    env_id: str,
    episodes: int = 3,
    seed: int = 0,
    policy: str = "scripted",
    profile: str = "expert",
    max_steps: int | None = None,
    env_kwargs: dict[str, Any] | None = None,
    progress: bool = True,
    save_frame: str | Path | None = None,
) -> list[EpisodeResult]:
    """Run ``episodes`` episodes with seeds ``seed, seed+1, ...``; one seed drives env and operator.

    ``policy="scripted"`` uses :func:`sa_gym.operators.make_operator` with ``profile``;
    ``"random"`` samples the action space (seeded).
    """
    if episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be >= 1")
    if policy not in ("random", "scripted"):
        raise ValueError(f"policy={policy!r} must be 'random' or 'scripted'")
    if env_id not in gym.registry:
        raise ValueError(f"env_id={env_id!r} is not registered; see `sa-gym envs` for the ids")
    if save_frame and Path(save_frame).suffix.lower() != ".png":
        raise ValueError(f"save_frame={str(save_frame)!r} must end in .png (the frame is written as a PNG image)")
    kwargs = dict(env_kwargs or {})
    if save_frame:
        kwargs["render_mode"] = "rgb_array"
    # lazy: the operators package pulls in scikit-learn
    from sa_gym.operators.base import play_episode

    env = gym.make(env_id, **kwargs)
    operator = None
    if policy == "scripted":
        from sa_gym.operators import make_operator

        operator = make_operator(env, profile=profile)
    limit = max_steps or env.spec.max_episode_steps or 1000
    results: list[EpisodeResult] = []
    bar = _progress(total=episodes, enabled=progress, desc=f"{env_id} ({policy})")
    if operator is None:
        operator = _RandomActions(env.action_space)
    try:
        for k in range(episodes):
            s = seed + k
            obs, info = env.reset(seed=s)
            operator.reset(seed=s)
            ret, collisions, success, perr = 0.0, 0, False, False

            def measure(action, obs, r, term, trunc, info):
                nonlocal ret, collisions, success, perr
                ret += float(r)
                collisions += int(bool(info.get("collision", False)))
                success = success or bool(info.get("success", False))
                perr = perr or bool(info.get("physics_error"))

            end = play_episode(env, operator, obs, info, on_step=measure, max_steps=limit)
            steps, info = end.steps, end.info
            task = str(info["intent"]["task"]) if "intent" in info else f"{info.get('cycle', '-')} cycles"
            results.append(EpisodeResult(s, task, steps, ret, success, collisions, perr))
            bar.update(1)
            bar.set_postfix(success=f"{np.mean([r.success for r in results]):.0%}")
        if save_frame:
            _write_png(Path(save_frame), env.render())
    finally:
        bar.close()
        env.close()
    return results


def rollout_summary(results: list[EpisodeResult]) -> tuple[tuple[str, ...], list[tuple[str, ...]], str]:
    """Table header, one row per episode, and a totals line."""
    header = ("seed", "task", "steps", "return", "success", "collision steps")
    rows = [(str(r.seed), r.task, str(r.steps), f"{r.ret:.2f}", "yes" if r.success else "no",
             str(r.collisions)) for r in results]
    n = len(results)
    totals = (f"{n} episodes: success rate {np.mean([r.success for r in results]):.0%}, "
              f"mean return {np.mean([r.ret for r in results]):.2f}, "
              f"mean length {np.mean([r.steps for r in results]):.0f} steps, "
              f"physics errors {sum(r.physics_error for r in results)}")
    return header, rows, totals


def _progress(total: int, enabled: bool, desc: str):
    from tqdm.auto import tqdm

    return tqdm(total=total, disable=not enabled, desc=desc, unit="ep", leave=False)


def _write_png(path: Path, frame: np.ndarray) -> None:
    """Write an RGB frame as PNG (atomically), with imageio or matplotlib."""
    import io

    from sa_gym._io import atomic_write

    try:
        import imageio.v3 as iio

        data = iio.imwrite("<bytes>", frame, extension=".png")
    except ImportError:
        try:
            import matplotlib.image as mpimg
        except ImportError as exc:
            raise ImportError('writing a PNG needs matplotlib: pip install "sa_gym[plots]"') from exc
        buf = io.BytesIO()
        mpimg.imsave(buf, frame, format="png")
        data = buf.getvalue()
    atomic_write(path, data)
