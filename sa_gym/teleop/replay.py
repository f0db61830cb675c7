"""Replay a recorded episode in the window, or write it as a video (``sa-gym replay``).

The episode is re-simulated: the env of the recording (``Episode.env_id`` and the dataset's
``metadata["env_kwargs"]``, which :func:`~sa_gym.teleop.session.run_session` stores) is reset
with the episode's seed and options and stepped with the recorded *executed* commands
(``Episode.executed``: what reached the robot after latency and assistance), so no
recogniser or task structure is needed; the overlays come from the recorded telemetry
(``Episode.infos``: alpha, entropy, recognised component, operator / autonomous command, flash
card). :func:`replay_episode` reports the largest deviation of the replayed pose from the
recorded one (``drift``: 0 up to rounding for a recording of this version of the env).

Videos: ``.gif`` through Pillow (installed with matplotlib: ``pip install "sa_gym[plots]"``),
``.mp4`` through imageio-ffmpeg when it is installed (``pip install imageio-ffmpeg``).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from sa_gym._io import atomic_write_stream

__all__ = ["VIDEO_SUFFIXES", "replay_episode", "write_video"]

VIDEO_SUFFIXES = (".gif", ".mp4")


def _info_row(ep, k: int) -> dict[str, Any]:
    row: dict[str, Any] = {}
    for key, arr in ep.infos.items():
        if key.endswith("#present"):
            continue
        mask = ep.infos.get(f"{key}#present")
        if mask is not None and not bool(mask[k]):
            continue
        row[key] = arr[k]
    return row


def write_video(frames: list[np.ndarray], path: str | os.PathLike, fps: float) -> Path:
    """Write ``frames`` (``(H, W, 3)`` uint8) to ``path`` (``.gif`` or ``.mp4``) atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"--video {str(path)!r} must end in {' or '.join(VIDEO_SUFFIXES)}")
    if not frames:
        raise ValueError("no frames to write: the episode has no steps")
    if suffix == ".gif":
        try:
            from PIL import Image
        except ImportError as exc:
            raise ImportError('a GIF needs Pillow: pip install pillow (or "sa_gym[plots]")') from exc
        images = [Image.fromarray(np.asarray(f, dtype=np.uint8)) for f in frames]
        duration = max(20, round(1000.0 / fps))
        return atomic_write_stream(path, lambda fh: images[0].save(fh, format="GIF", save_all=True,
                                                                   append_images=images[1:], duration=duration,
                                                                   loop=0))
    try:
        import imageio_ffmpeg
    except ImportError as exc:
        raise ImportError("an .mp4 needs imageio-ffmpeg: pip install imageio-ffmpeg (or write a .gif)") from exc
    h, w = frames[0].shape[:2]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp.mp4")
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        writer = imageio_ffmpeg.write_frames(str(tmp), (w, h), fps=fps, macro_block_size=1)
        writer.send(None)
        for f in frames:
            writer.send(np.ascontiguousarray(f, dtype=np.uint8))
        writer.close()
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def replay_episode(dataset, episode: int = 0, *, window=None, video: str | os.PathLike | None = None,
                   realtime: bool = True, size: tuple[int, int] = (960, 540)) -> dict[str, Any]:
    """Re-simulate episode ``episode`` of ``dataset`` (a :class:`~sa_gym.data.DemoDataset` or a
    ``.npz`` path) and show it in ``window`` (a :class:`~sa_gym.teleop.window.TeleopWindow`
    is opened when None and no ``video`` is asked for) or write it to ``video``.

    Returns ``steps``, ``drift`` (max distance between replayed and recorded pose: indoor
    ``pose``, excavator ``joint_pos``), ``video`` (the path or None) and ``quit``.
    """
    import sa_gym  # noqa: F401 (registers the ids)
    from sa_gym.data import DemoDataset
    from sa_gym.teleop.session import FixedStepClock
    from sa_gym.teleop.window import TeleopWindow

    ds = DemoDataset.load(dataset) if isinstance(dataset, (str, os.PathLike)) else dataset
    if isinstance(episode, bool) or not isinstance(episode, (int, np.integer)) or not 0 <= episode < len(ds):
        raise ValueError(f"--episode {episode!r} is out of range: the file holds {len(ds)} episode(s), 0..{len(ds) - 1}")
    if video is not None and Path(video).suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"--video {str(video)!r} must end in {' or '.join(VIDEO_SUFFIXES)}")
    ep = ds[int(episode)]
    env_id = ep.env_id or ds.metadata.get("env_id")
    if not env_id:
        raise ValueError(f"episode {episode} names no env id, so it cannot be re-simulated")
    kwargs = dict(ds.metadata.get("env_kwargs") or {})
    if ep.scenario and "scenario" not in kwargs and "Indoor" in env_id:
        kwargs["scenario"] = ep.scenario
    n = int(ep.actions.shape[0])
    env = gym.make(env_id, render_mode="rgb_array", max_episode_steps=n + 1, **kwargs)
    own_window = window is None
    if own_window:
        window = TeleopWindow(env, title=f"sa-gym replay: episode {episode}", size=size, display=video is None,
                              n_steps=ds.metadata.get("hint_n_steps"))
    obs, info = env.reset(seed=ep.seed, options=ep.options or None)
    key = "pose" if "pose" in ep.observations else "joint_pos"
    recorded = np.asarray(ep.observations[key], dtype=float)
    drift = float(np.max(np.abs(np.asarray(obs[key], float) - recorded[0])))
    frames: list[np.ndarray] = []
    clock = FixedStepClock(float(env.unwrapped.dt), realtime=realtime and video is None)
    quit_, steps = False, 0
    collisions, touching = 0, False
    pg = window.pg
    try:
        clock.start()
        for k in range(n):
            for ev in window.poll():
                if ev.type == pg.QUIT or (ev.type == pg.KEYDOWN and ev.key == pg.K_ESCAPE):
                    quit_ = True
            if quit_:
                break
            obs, _, _, _, info = env.step(np.asarray(ep.executed[k]))
            drift = max(drift, float(np.max(np.abs(np.asarray(obs[key], float) - recorded[k + 1]))))
            shown = {**info, **_info_row(ep, k)}
            hit = bool(shown.get("collision", False))
            collisions += int(hit and not touching)
            touching = hit
            hud = {"time": (k + 1) * float(env.unwrapped.dt), "episode": f"replay {episode}",
                   "task": str(ep.metadata.get("participant") or ep.operator_profile or "-"),
                   "collisions": collisions, "missed": clock.missed}
            frame = window.view_frame(first=k == 0) if window.renderer is not None else None
            window.draw(obs, shown, hud, frame=frame)
            if video is not None:
                frames.append(window.pixels())
            clock.tick()
            steps = k + 1
    finally:
        if own_window:
            window.close()
        env.close()
    out = None
    if video is not None:
        out = str(write_video(frames, video, fps=1.0 / float(env.unwrapped.dt)))
    return {"steps": steps, "drift": drift, "video": out, "quit": quit_}
