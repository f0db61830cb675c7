"""The teleoperation session: the env stack a person drives, the real-time loop, the recording.

:func:`build_teleop_env` makes the stack, outermost first::

    DemonstrationRecorder(CommandLatency(AssistanceWrapper | SubgoalHintWrapper | OracleCard(
        StepTimer(gym.make(env_id, render_mode="rgb_array")))))

(the latency is the channel from the person to the robot; the assistance runs on the robot,
as :mod:`sa_gym.wrappers.assistance` prescribes; the recorder outside everything records the
person's command). :func:`run_session` is the loop: each frame it reads the window's events
(``P`` pause, ``R`` reset the episode, ``C`` camera, ``Esc`` or closing the window quit), gives
them to the :class:`~sa_gym.teleop.HumanOperator`, steps the env with its command
(:func:`~sa_gym.operators.base.play_episode`'s loop, one step per frame), draws the window
and waits for the next tick of a :class:`FixedStepClock` at the env's control rate. A frame
whose work overruns its deadline is a *missed deadline*: counted, shown in the HUD, and the
clock re-anchors (no catch-up burst). The recording is saved atomically
(:meth:`DemoDataset.save`) at every episode end and when the session ends for any reason
(quit, window close, ``Ctrl-C`` -- a ``KeyboardInterrupt`` anywhere in the loop -- or an
error): the episode in progress is kept, with ``metadata["interrupted"] = True``.

Timing (:attr:`SessionResult.timing`, ms per frame): ``sim`` (the bare env's ``step``),
``recognition`` (the wrappers around it: recognition and blending, or the flash card),
``render`` (MuJoCo offscreen, per render: on the window's render thread by default, so not
part of the loop's frame), ``draw`` (the pygame panel, overlays, HUD, flip), ``frame`` (all of
a frame's work in the loop); ``missed_per_minute`` of wall-clock time while running;
``view_renders`` (fresh MuJoCo images shown).
"""

from __future__ import annotations

import contextlib
import math
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np

from sa_gym.teleop.operator import HumanOperator, record_metadata
from sa_gym.teleop.window import env_kind

__all__ = ["FixedStepClock", "OracleCard", "SessionResult", "StepTimer", "build_teleop_env", "parse_assist",
           "run_session"]

#: the hint / assistance telemetry recorded besides the recorder's defaults (for replay overlays)
TELEOP_INFO_KEYS = ("success", "collision", "task_progress", "confidence", "component_index", "hint_step",
                    "hint_levers", "hint_target_pose", "hint_progress", "hint_n_steps")
#: ``--assist`` choices besides ``fixed:A``
ASSIST_CHOICES = ("none", "confidence", "entropy_gated")
HINT_CHOICES = ("learned", "oracle", "none")


class FixedStepClock:
    """Ticks every ``dt`` seconds of wall time (deadline ``k`` at ``t0 + k dt``).

    :meth:`tick` ends a frame: it sleeps until the next deadline, or -- when the frame's work
    already passed it -- counts a missed deadline and re-anchors at now (the next frame gets a
    full period; no burst of catch-up frames). ``realtime=False`` never sleeps (missed
    deadlines are still counted). ``time_fn`` / ``sleep_fn`` are seams for tests.
    """

    def __init__(self, dt: float, *, realtime: bool = True, time_fn: Callable[[], float] = time.perf_counter,
                 sleep_fn: Callable[[float], None] = time.sleep):
        if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt={dt!r} must be a positive period in seconds")
        self.dt, self.realtime = float(dt), bool(realtime)
        self._now, self._sleep = time_fn, sleep_fn
        self.frames = 0
        self.missed = 0
        self.running_time = 0.0
        self._deadline: float | None = None
        self._last: float | None = None

    def start(self) -> None:
        """(Re)anchor at now: after a reset or the end of a pause."""
        now = self._now()
        self._deadline = now + self.dt
        self._last = now

    def tick(self) -> bool:
        """End a frame; returns True when it missed its deadline."""
        if self._deadline is None:
            self.start()
        now = self._now()
        self.frames += 1
        missed = now > self._deadline
        if missed:
            self.missed += 1
            self._deadline = now + self.dt
        else:
            if self.realtime:
                self._sleep(self._deadline - now)
            self._deadline += self.dt
        after = self._now()
        self.running_time += after - self._last
        self._last = after
        return missed

    @property
    def missed_per_minute(self) -> float:
        return 60.0 * self.missed / self.running_time if self.running_time > 0 else 0.0


class StepTimer(gym.Wrapper):
    """Times the wrapped env's ``step`` (``last_ms``): the simulation part of a frame."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.last_ms = 0.0

    def step(self, action):
        t0 = time.perf_counter()
        out = self.env.step(action)
        self.last_ms = 1e3 * (time.perf_counter() - t0)
        return out


class OracleCard(gym.Wrapper):
    """A perfect flash card from the excavator env's ground truth (``--hints oracle``): the
    current phase's key pose ``info["target_pose"]`` as ``hint_target_pose``, the lever
    directions ``sign(q* - q)`` towards ``info["target_joint_pos"]`` (0 within ``deadband``
    rad), the progress ``1 - |q* - q| / |q* - q_0|`` since the phase began, and the step
    ``cycle * 6 + phase_index`` of ``hint_n_steps = 6 * n_cycles``. Adds ``info`` entries only
    (the observation is unchanged)."""

    def __init__(self, env: gym.Env, deadband: float = 0.05):
        super().__init__(env)
        self.deadband = float(deadband)
        self._start = None
        self._phase = None

    def _card(self, obs, info):
        q = np.asarray(obs["joint_pos"], dtype=float)
        qs = np.asarray(info["target_joint_pos"], dtype=float)
        step = int(info["cycle"]) * 6 + int(info["phase_index"])
        if step != self._phase:
            self._phase, self._start = step, float(np.linalg.norm(qs - q))
        d = qs - q
        levers = np.sign(d)
        levers[np.abs(d) <= self.deadband] = 0.0
        info["hint_target_pose"] = np.asarray(info["target_pose"], dtype=float).copy()
        info["hint_levers"] = levers
        info["hint_progress"] = float(np.clip(1.0 - np.linalg.norm(d) / max(self._start, 1e-9), 0.0, 1.0))
        info["hint_step"] = step
        info["hint_n_steps"] = 6 * int(getattr(self.env.unwrapped, "n_cycles", 1))
        return info

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._phase = None
        return obs, self._card(obs, info)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._card(obs, info)


def parse_assist(text: str):
    """``--assist`` -> an arbitration policy for :class:`~sa_gym.wrappers.AssistanceWrapper`
    (``"none"``, ``"confidence"``, ``"entropy_gated"``, ``"fixed:A"`` with ``A`` in [0, 1])."""
    from sa_gym.assist.arbitration import FixedAlpha, make_policy

    text = str(text)
    if text.startswith("fixed:"):
        try:
            a = float(text.split(":", 1)[1])
        except ValueError:
            a = float("nan")
        if not (0.0 <= a <= 1.0):
            raise ValueError(f"--assist {text!r}: fixed:A needs A in [0, 1], e.g. fixed:0.5")
        return FixedAlpha(a)
    if text not in ASSIST_CHOICES:
        raise ValueError(f"--assist {text!r} is not a policy; use one of {', '.join(ASSIST_CHOICES)} or fixed:A")
    return make_policy(text)


def build_teleop_env(env_id: str, *, assist: str = "none", recognizer=None, hints: str = "none", structure=None,
                     latency: float = 0.0, env_kwargs: Mapping[str, Any] | None = None, width: int = 480,
                     height: int = 480, max_episode_steps: int | None = None):
    """The env stack of a teleoperation session (module docstring); returns the recorder
    (outermost). ``assist`` (indoor) needs a fitted ``recognizer`` unless it is ``"none"``;
    ``hints="learned"`` (excavator) needs a :class:`~sa_gym.assist.TaskStructure`,
    ``"oracle"`` uses :class:`OracleCard`. ``latency`` is seconds of command delay
    (:class:`~sa_gym.wrappers.CommandLatency`). The recorder's dataset-level facts (env id
    and kwargs, assistance, hints, latency) are in ``recorder.session_metadata``."""
    import sa_gym  # noqa: F401 (registers the ids)
    from sa_gym.data import DemonstrationRecorder
    from sa_gym.data.collect import EXCAVATOR_GROUND_TRUTH_KEYS
    from sa_gym.wrappers import CommandLatency

    if hints not in HINT_CHOICES:
        raise ValueError(f"hints={hints!r} must be one of {HINT_CHOICES}")
    if isinstance(latency, bool) or not isinstance(latency, (int, float)) or not (math.isfinite(latency) and latency >= 0):
        raise ValueError(f"latency={latency!r} must be a non-negative number of seconds")
    kwargs = dict(env_kwargs or {})
    make_kwargs = {**kwargs, "render_mode": "rgb_array", "width": int(width), "height": int(height)}
    if max_episode_steps is not None:
        make_kwargs["max_episode_steps"] = int(max_episode_steps)
    env = gym.make(env_id, **make_kwargs)
    kind = env_kind(env)
    policy = parse_assist(assist)
    if kind == "excavator" and assist != "none":
        raise ValueError(f"--assist {assist!r} blends indoor joystick commands; the excavator takes --hints")
    if kind == "indoor" and hints != "none":
        raise ValueError(f"--hints {hints!r} are the excavator's flash cards; the indoor robot takes --assist")
    env = StepTimer(env)
    if assist != "none":
        if recognizer is None:
            raise ValueError(f"--assist {assist!r} needs a fitted TaskRecognizer (recognizer=...)")
        from sa_gym.wrappers import AssistanceWrapper

        env = AssistanceWrapper(env, recognizer, arbitration=policy)
    if hints == "learned":
        if structure is None:
            raise ValueError("--hints learned needs a TaskStructure (structure=...)")
        from sa_gym.wrappers import SubgoalHintWrapper

        env = SubgoalHintWrapper(env, structure)
    elif hints == "oracle":
        env = OracleCard(env)
    if latency > 0:
        env = CommandLatency(env, delay_s=float(latency))
    rec_kwargs: dict[str, Any] = {"extra_info_keys": TELEOP_INFO_KEYS}
    if kind == "excavator":
        rec_kwargs.update(ground_truth_keys=EXCAVATOR_GROUND_TRUTH_KEYS, candidates_key=None)
    rec = DemonstrationRecorder(env, operator_profile=HumanOperator.profile_name, **rec_kwargs)
    rec.session_metadata = {"env_id": env_id, "env_kwargs": kwargs, "assist": assist, "hints": hints,
                            "latency": float(latency),
                            "hint_n_steps": int(structure.n_steps) if hints == "learned" else None}
    return rec


@dataclass
class SessionResult:
    """What :func:`run_session` did: ``episodes`` (per episode: ``seed``, ``steps``,
    ``time`` s, ``success``, ``collisions``, ``terminated``, ``truncated``, ``interrupted``),
    ``quit`` (the person quit / closed the window), ``reason`` (``"done"``, ``"seconds"``,
    ``"quit"``, ``"interrupt"``), ``timing`` (see the module docstring), ``frames``,
    ``missed`` deadlines, ``record`` (the saved path or None)."""

    episodes: list[dict] = field(default_factory=list)
    quit: bool = False
    reason: str = "done"
    timing: dict = field(default_factory=dict)
    frames: int = 0
    missed: int = 0
    record: str | None = None


def _find(env, cls):
    while env is not None:
        if isinstance(env, cls):
            return env
        env = getattr(env, "env", None)
    return None


def _task_label(info) -> str:
    intent = info.get("intent")
    if isinstance(intent, Mapping) and "task" in intent:
        return f"{intent['task']} -> {intent.get('target', '?')}"
    if "load_target" in info:
        return f"load the truck ({float(info['load_target']):.1f} buckets)"
    return "-"


def _timing_summary(samples: Mapping[str, list[float]], clock: FixedStepClock) -> dict:
    out: dict[str, Any] = {}
    for key, vals in samples.items():
        if vals:
            a = np.asarray(vals)
            out[key] = {"mean_ms": float(a.mean()), "p95_ms": float(np.percentile(a, 95)), "max_ms": float(a.max())}
    out.update(frames=clock.frames, missed=clock.missed, running_s=clock.running_time,
               missed_per_minute=clock.missed_per_minute, period_ms=1e3 * clock.dt)
    return out


def _ema(old: float | None, new: float, w: float = 0.2) -> float:
    return new if old is None else (1 - w) * old + w * new


def _render_interval(render_every, ema: Mapping[str, float], dt: float) -> int:
    """Frames between two MuJoCo renders (see ``run_session(render_every=...)``)."""
    if render_every != "auto":
        return int(render_every)
    if "render" not in ema or "rest" not in ema:
        return 1
    budget = 1e3 * dt - ema["rest"]
    if budget <= 0:
        return 10
    return int(min(10, max(1, math.ceil(ema["render"] / budget))))


def run_session(env, operator: HumanOperator, *, window=None, episodes: int = 1, seed: int | None = 0,
                seconds: float | None = None, record: str | os.PathLike | None = None,
                metadata: Mapping[str, Any] | None = None, realtime: bool = True,
                screenshot: str | os.PathLike | None = None,
                on_step: Callable[..., None] | None = None, render_every: int | str = "auto",
                options: Mapping[str, Any] | None = None) -> SessionResult:
    """Run ``episodes`` episodes of ``operator`` on ``env`` (module docstring).

    Args:
        env: the stack from :func:`build_teleop_env` (a ``DemonstrationRecorder`` outermost
            for a recording); closed at the end.
        operator: the :class:`~sa_gym.teleop.HumanOperator`.
        window: a :class:`~sa_gym.teleop.window.TeleopWindow` (None: headless, no drawing).
        episodes: episodes to run (each ends on termination / truncation, ``R``, or quit).
        seed: episode ``k`` is reset with ``seed + k`` (None: unseeded).
        seconds: stop after this much env time in total (None: no limit).
        record: the ``.npz`` path the recording is saved to (atomically) after every
            episode and at the end, whatever ends the session.
        metadata: extra dataset-level facts (participant, condition ...), merged over the
            operator's and the stack's ``session_metadata``.
        realtime: sleep to the control rate (False: as fast as possible).
        screenshot: write the window's last frame to this PNG at the end.
        on_step: ``f(action, obs, reward, terminated, truncated, info)`` after every step.
        options: the ``env.reset`` options of every episode (indoor: ``{"task": "DC"}``,
            ``{"start_pose": ...}``).
        render_every: without the window's render thread (``TeleopWindow(render_thread=
            False)``): draw a fresh MuJoCo frame every this many frames, or ``"auto"``: every
            ``ceil(render / (period - rest))`` frames from running averages of the render
            time and the rest of a frame's work, so that software OpenGL (llvmpipe, ~100 ms a
            frame on a loaded CPU) does not miss every deadline; the 2D panel and the
            overlays are redrawn every frame.

    A ``KeyboardInterrupt`` (Ctrl-C) is re-raised after the recording is saved.
    """
    from sa_gym.data import DemonstrationRecorder

    if isinstance(episodes, bool) or not isinstance(episodes, (int, np.integer)) or episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be a positive integer")
    if seconds is not None and not (isinstance(seconds, (int, float)) and math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"seconds={seconds!r} must be None or a positive number of env seconds")
    if record is not None and not str(record).endswith(".npz"):
        raise ValueError(f"record={str(record)!r} must end in .npz (a demonstration file)")
    if render_every != "auto" and (isinstance(render_every, bool) or not isinstance(render_every, (int, np.integer))
                                   or render_every < 1):
        raise ValueError(f"render_every={render_every!r} must be 'auto' or a positive integer")
    recorder = _find(env, DemonstrationRecorder)
    timer = _find(env, StepTimer)
    dt = float(getattr(env.unwrapped, "dt", operator.dt))
    clock = FixedStepClock(dt, realtime=realtime)
    samples: dict[str, list[float]] = {"sim": [], "recognition": [], "render": [], "draw": [], "frame": []}
    result = SessionResult(record=None if record is None else os.fspath(record))
    meta = {**operator.metadata(), **dict(getattr(recorder, "session_metadata", {}) or {}), **dict(metadata or {})}
    pg = window.pg if window is not None else None
    env_time = 0.0

    def save():
        if recorder is not None and record is not None:
            recorder.dataset(metadata=meta).save(record)

    def handle(events) -> str | None:
        action = None
        for ev in events:
            if ev.type == pg.QUIT:
                return "quit"
            if ev.type == pg.KEYDOWN:
                if ev.key == pg.K_ESCAPE:
                    return "quit"
                if ev.key == pg.K_p:
                    action = "pause"
                elif ev.key == pg.K_r:
                    action = "reset"
                elif ev.key == pg.K_c:
                    window.cycle_camera()
        return action

    frame, since_render, ema = None, 0, {}
    try:
        k = 0
        while k < episodes and result.reason == "done":
            ep_seed = None if seed is None else int(seed) + k
            obs, info = env.reset(seed=ep_seed, options=None if options is None else dict(options))
            operator.reset(seed=ep_seed)
            if recorder is not None:
                record_metadata(recorder, operator)
            stats = {"seed": ep_seed, "steps": 0, "time": 0.0, "success": False, "collisions": 0,
                     "terminated": False, "truncated": False, "interrupted": False}
            touching, paused, hud_label = False, False, None
            clock.start()
            while True:
                t0 = time.perf_counter()
                events = window.poll() if window is not None else []
                command = handle(events) if window is not None else None
                if command == "quit":
                    result.quit, result.reason = True, "quit"
                    stats["interrupted"] = True
                    break
                if command == "pause":
                    paused = not paused
                    if not paused:
                        clock.start()
                if command == "reset":
                    stats["interrupted"] = True
                    break
                if not paused:
                    operator.feed(events)
                    action = operator.act(obs, info)
                    ts = time.perf_counter()
                    obs, reward, terminated, truncated, info = env.step(action)
                    step_ms = 1e3 * (time.perf_counter() - ts)
                    sim_ms = timer.last_ms if timer is not None else step_ms
                    samples["sim"].append(sim_ms)
                    samples["recognition"].append(max(0.0, step_ms - sim_ms))
                    env_time += dt
                    stats["steps"] += 1
                    stats["time"] = stats["steps"] * dt
                    hit = bool(info.get("collision", False))
                    stats["collisions"] += int(hit and not touching)
                    touching = hit
                    stats["success"] = bool(info.get("success", False))
                    stats["terminated"], stats["truncated"] = bool(terminated), bool(truncated)
                    if on_step is not None:
                        on_step(action, obs, reward, terminated, truncated, info)
                if window is not None:
                    tr = time.perf_counter()
                    if window.renderer is not None or not window.show_view:  # on its own thread, or none
                        frame = window.view_frame(first=frame is None)
                    elif frame is None or since_render + 1 >= _render_interval(render_every, ema, dt):
                        frame = window.base.render()
                        since_render = 0
                        ema["render"] = _ema(ema.get("render"), 1e3 * (time.perf_counter() - tr))
                        samples["render"].append(1e3 * (time.perf_counter() - tr))
                    else:
                        since_render += 1
                    td = time.perf_counter()
                    hud = {"time": stats["time"], "episode": f"{k + 1}/{episodes}", "task": _task_label(info),
                           "collisions": stats["collisions"], "missed": clock.missed, "paused": paused,
                           "label": hud_label}
                    window.draw(obs, info, hud, frame=frame)
                    samples["draw"].append(1e3 * (time.perf_counter() - td))
                    ema["rest"] = _ema(ema.get("rest"), 1e3 * (time.perf_counter() - t0) - 1e3 * (td - tr))
                samples["frame"].append(1e3 * (time.perf_counter() - t0))
                clock.tick()
                if not paused and (stats["terminated"] or stats["truncated"]):
                    break
                if seconds is not None and env_time >= float(seconds) - 1e-9:
                    result.reason = "seconds"
                    stats["interrupted"] = not (stats["terminated"] or stats["truncated"])
                    break
            result.episodes.append(stats)
            if not stats["interrupted"]:
                save()
            if command == "reset":  # R: the same episode again (the next reset closes this one, interrupted)
                continue
            k += 1
    except KeyboardInterrupt:
        result.reason = "interrupt"
        raise
    finally:
        result.frames, result.missed = clock.frames, clock.missed
        if window is not None and window.renderer is not None:
            samples["render"] = list(window.renderer.render_ms)
        result.timing = _timing_summary(samples, clock)
        if window is not None and window.renderer is not None:
            result.timing["view_renders"] = window.renderer.renders
        if window is not None and screenshot is not None and window.last_frame is not None:
            window.screenshot(screenshot)
        with contextlib.suppress(Exception):
            env.close()  # the recorder closes the episode in progress (interrupted)
        save()
    return result
