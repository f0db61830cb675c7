"""`IndoorTeleopEnv`: a holonomic robot with a 2D laser, driven by a joystick (Gao et al. 2016)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from functools import partial
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from sa_gym.envs._contract import check_action
from sa_gym.envs._lazy import LazyDict
from sa_gym.envs._params import choice, integer, params, real, reals
from sa_gym.envs.indoor.geometry import clearance, segment_clearance
from sa_gym.envs.indoor.model import build_model, laser_geomgroup
from sa_gym.envs.indoor.scenario import ROBOT_RADIUS, Scenario, load_scenario
from sa_gym.envs.indoor.semantics import Component, SemanticMap, to_robot_frame
from sa_gym.envs.indoor.tasks import (
    TASK_CODES,
    TASK_TARGET_TYPE,
    TaskParams,
    init_task,
    task_code,
    update_task,
)

REWARD_TERMS = ("progress", "collision", "time", "success")
#: upper limits of the settings (beyond them the env is no longer a teleoperation task)
MAX_LASER_BEAMS = 10_000
MAX_LASER_RANGE = 1000.0  #: m
MAX_SUBSTEPS = 50  #: control steps of at most 1 s (control_hz >= 1 at the 0.02 s timestep)
MAX_IMAGE_SIZE = 8192
MAX_REWARD_WEIGHT = 1e6
#: (scenario, spawn_distance, task_params) -> {task: [target ids no start pose was found for]}
_UNREACHABLE: dict[tuple, dict[str, list[str]]] = {}


class IndoorTeleopEnv(gym.Env):
    """Joystick teleoperation of a holonomic indoor robot among doorways, objects, walls, a
    docking table and gaps, perceived with a 2D laser range finder.

    ## Description
    The robot of Gao et al. (ICINCO 2016) — a holonomic base (x/y slides and a yaw hinge,
    velocity-servoed by MuJoCo ``velocity`` actuators with limited force, so it really stops
    against walls and objects) carrying a planar laser at 0.2 m. Each episode draws one of
    seven contextual task types and a target semantic component (or takes them from
    ``reset(options=...)``); the task and target are the operator's hidden intent, given in
    ``info["intent"]``, never in the observation.

    ## Action space
    ``Box(-1, 1, (3,), float32)``: the joystick ``u = (v_x, v_y, v_omega)`` in the robot frame.

    | index | meaning                          | scaled to               |
    |-------|----------------------------------|-------------------------|
    | 0     | forward velocity v_x             | ``max_linear_speed`` m/s  |
    | 1     | leftward velocity v_y            | ``max_linear_speed`` m/s  |
    | 2     | yaw rate v_omega (counter-clockwise) | ``max_angular_speed`` rad/s |

    Finite values outside ``[-1, 1]`` are clipped; a wrong shape or NaN/inf raises ``ValueError``,
    bool, complex or string values raise ``TypeError`` (they are not coerced).

    ## Observation space
    A flat ``Dict`` (keys sorted by gymnasium):

    | key            | shape          | meaning                                                |
    |----------------|----------------|--------------------------------------------------------|
    | ``laser``        | (laser_beams,) | ranges in m, ``[0, laser_range]``; no return = range*  |
    | ``last_command`` | (3,)           | the (clipped) joystick command of the previous step    |
    | ``pose``         | (3,)           | (x, y, yaw) in the map frame (the paper's SLAM pose)   |
    | ``velocity``     | (3,)           | (v_x, v_y, v_omega) in the robot frame, clipped to 2x max |

    Beam ``k`` points at angle ``-fov/2 + k * fov / laser_beams`` from the robot's heading
    (counter-clockwise positive); Gaussian range noise of std ``laser_noise_std``, added before
    the clip to ``[0, laser_range]``. (*) A beam with no return within ``laser_range`` (no hit,
    or the nearest hit farther) reads ``laser_range`` plus its noise, then clipped.

    ## Info
    ``intent`` (task code, target id, target type, target point in robot and map frame),
    ``candidates`` (every semantic component: ``ids``, ``types``, ``points`` (M, 2) in the
    robot frame, ``distances`` (M,); a :class:`~sa_gym.envs._lazy.LazyDict` that computes the
    points and distances when it is first read, the numbers of that step), ``collision``,
    ``success``, ``reward_terms``, ``task_progress``, ``physics_error`` (only when the physics
    failed); after ``step`` also ``u_exec``, the command applied (float64, clipped to
    ``[-1, 1]``).

    ## Rewards
    ``reward == sum(info["reward_terms"].values())`` with terms
    ``progress = clip(progress_scale * (phi_t - phi_{t-1}), -1, 1)`` (phi: the task's
    potential in metres, see :mod:`sa_gym.envs.indoor.tasks`), ``collision =
    -collision_penalty`` while touching anything, ``time = -time_penalty``,
    ``success = success_bonus`` on the step the task succeeds. Every term is bounded.

    ## Starting state
    A seeded random pose with at least 0.2 m of clearance, between ``spawn_distance`` of the
    target, with a clear line of sight to it (to its pre-docking point for docking); the yaw
    is uniform. ``options={"start_pose": (x, y, yaw)}`` overrides it; the centre must be inside
    the bounds and the hull clear of every wall, object and table leg (else ``ValueError``).
    Targets for which no such start exists are dropped at construction
    (``unreachable_targets``); a fixed ``task`` left without one raises ``ValueError`` there.

    ## Episode end
    Terminates on task success. Truncates on a physics failure (a non-finite state or a new
    MuJoCo warning: ``info["physics_error"]``, with a copy of the last valid observation; the
    next ``step`` raises ``RuntimeError`` until ``reset``) and at ``max_episode_steps`` of the
    registration (600 steps = 60 s). ``step`` or ``render`` before ``reset`` raise ``RuntimeError``.

    ## Arguments
    ``scenario`` (bundled name, JSON path or :class:`Scenario`; default ``"office"``),
    ``task`` (code such as ``"DC"``, name, or ``None`` for a random task per episode),
    ``max_linear_speed=0.5``, ``max_angular_speed=1.0``, ``control_hz=10.0``,
    ``laser_beams=180``, ``laser_fov=2*pi``, ``laser_range=10.0``, ``laser_noise_std=0.01``,
    ``spawn_distance=(1.2, 4.0)``, ``task_params=TaskParams()``, ``progress_scale=10.0``,
    ``collision_penalty=0.5``, ``time_penalty=0.01``, ``success_bonus=10.0``,
    ``render_mode`` (``None`` or ``"rgb_array"``), ``width=480``, ``height=480``,
    ``camera="overview"`` (top-down) or ``"chase"``.

    Every number is checked (``sa_gym.envs._params``): NumPy scalars are accepted, bools and
    strings raise ``TypeError``, NaN/inf and out-of-range values ``ValueError`` naming the
    argument. Reward weights lie within +-1e6; speeds are positive and at most what the
    drives deliver (2.12 m/s, 6 rad/s); ``control_hz`` must give a whole number of 1..50
    physics substeps of 0.02 s (50 / k Hz: 50, 25, 16.67, 12.5, 10, ... 1); ``laser_beams``
    1..10000; ``laser_range`` at most 1000 m; ``laser_fov`` in (0, 2*pi]; ``spawn_distance``
    with 0 <= min < max; ``width``/``height`` 1..8192 pixels. ``scenario`` may also be a dict
    in the JSON schema and ``task_params`` a dict of :class:`TaskParams` fields (unknown keys
    are refused), as ``--env-kwargs`` JSON gives them.

    ## Version history
    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        scenario: str | Scenario = "office",
        task: str | None = None,
        *,
        max_linear_speed: float = 0.5,
        max_angular_speed: float = 1.0,
        control_hz: float = 10.0,
        laser_beams: int = 180,
        laser_fov: float = 2.0 * math.pi,
        laser_range: float = 10.0,
        laser_noise_std: float = 0.01,
        spawn_distance: tuple[float, float] = (1.2, 4.0),
        task_params: TaskParams | None = None,
        progress_scale: float = 10.0,
        collision_penalty: float = 0.5,
        time_penalty: float = 0.01,
        success_bonus: float = 10.0,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera: str = "overview",
    ):
        positive = {"low": 0.0, "low_open": True}
        self.max_linear_speed = real("max_linear_speed", max_linear_speed, **positive, fix="m/s")
        self.max_angular_speed = real("max_angular_speed", max_angular_speed, **positive, fix="rad/s")
        self.control_hz = real("control_hz", control_hz, **positive, fix="Hz")
        self.laser_range = real("laser_range", laser_range, **positive, high=MAX_LASER_RANGE, fix="metres")
        n_beams = integer("laser_beams", laser_beams, low=1, high=MAX_LASER_BEAMS)
        laser_fov = real("laser_fov", laser_fov, low=0.0, high=2.0 * math.pi, low_open=True,
                         fix="radians (2*pi = all round)")
        self.laser_noise_std = real("laser_noise_std", laser_noise_std, low=0.0, fix="metres (0 = no noise)")
        self.spawn_distance = reals("spawn_distance", spawn_distance, 2, low=0.0, fix="metres")
        if not self.spawn_distance[0] < self.spawn_distance[1]:
            raise ValueError(f"spawn_distance={spawn_distance!r} must be (min, max) with 0 <= min < max")
        self.task_params = params("task_params", task_params, TaskParams)
        weight = {"low": -MAX_REWARD_WEIGHT, "high": MAX_REWARD_WEIGHT}  # sums of terms stay finite
        self.progress_scale = real("progress_scale", progress_scale, **weight)
        self.collision_penalty = real("collision_penalty", collision_penalty, **weight)
        self.time_penalty = real("time_penalty", time_penalty, **weight)
        self.success_bonus = real("success_bonus", success_bonus, **weight)
        self.render_mode = choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        self.width = integer("width", width, low=1, high=MAX_IMAGE_SIZE, fix="pixels")
        self.height = integer("height", height, low=1, high=MAX_IMAGE_SIZE, fix="pixels")
        self.camera = choice("camera", camera, ("overview", "chase"))

        self.scenario = load_scenario(scenario)
        self.task = None if task is None else task_code(task)

        # -- physics ---------------------------------------------------------------------
        self.model = build_model(self.scenario)
        self.model.vis.global_.offwidth = max(self.width, self.model.vis.global_.offwidth)
        self.model.vis.global_.offheight = max(self.height, self.model.vis.global_.offheight)
        self.data = mujoco.MjData(self.model)
        self._check_drive_limits()
        dt = self.model.opt.timestep
        period = self.control_hz * dt  # a denormal control_hz makes it 0
        exact = 1.0 / period if period > 0 else math.inf
        self.n_substeps = int(round(exact)) if exact <= MAX_SUBSTEPS + 1 else MAX_SUBSTEPS + 1
        if not (1 <= self.n_substeps <= MAX_SUBSTEPS and abs(exact - self.n_substeps) <= 1e-6 * self.n_substeps):
            rate = 1.0 / dt
            valid = ", ".join(f"{rate / k:.4g}" for k in range(1, 11))
            raise ValueError(
                f"control_hz={control_hz!r} must divide the physics rate {rate:g} Hz (timestep {dt:g} s) into a "
                f"whole number of 1..{MAX_SUBSTEPS} substeps: use {rate:g} / k Hz, e.g. {valid}, ... "
                f"down to {rate / MAX_SUBSTEPS:g} Hz"
            )
        self.dt = self.n_substeps * dt
        self.metadata = {**self.metadata, "render_fps": max(1, int(round(self.control_hz)))}
        self._robot_body = self.model.body("robot").id
        self._qadr = np.array([self.model.joint(n).qposadr[0] for n in ("robot_x", "robot_y", "robot_yaw")])
        self._vadr = np.array([self.model.joint(n).dofadr[0] for n in ("robot_x", "robot_y", "robot_yaw")])
        self._qadr_t, self._vadr_t = tuple(self._qadr.tolist()), tuple(self._vadr.tolist())  # for scalar indexing
        self._laser_site = self.model.site("laser").id
        self._laser_z = float(self.model.site_pos[self._laser_site][2])
        step = laser_fov / n_beams
        self.beam_angles = -laser_fov / 2.0 + step * np.arange(n_beams) if laser_fov < 2 * math.pi else (
            -math.pi + step * np.arange(n_beams)
        )
        self._beam_cos, self._beam_sin = np.cos(self.beam_angles), np.sin(self.beam_angles)
        # the heading rotation of the beams in three array operations (_cast): x = bc c + (-bs) s,
        # y = bs c + bc s, term for term the products and sums of bc c - bs s and bs c + bc s
        self._beam_cs = np.stack([self._beam_cos, self._beam_sin])
        self._beam_sc = np.stack([-self._beam_sin, self._beam_cos])
        self._rot = np.empty((2, 2, n_beams))
        self._ray_vec = np.zeros((n_beams, 3))
        self._ray_dist = np.zeros(n_beams)
        self._ray_pnt = np.array([0.0, 0.0, self._laser_z])  # the laser's origin
        self._noise = np.zeros(n_beams)
        self._ray_geom = np.zeros(n_beams, dtype=np.int32)
        self._geomgroup = laser_geomgroup()

        # -- semantics and tasks ---------------------------------------------------------
        self.semantic_map = SemanticMap(self.scenario)
        self._obstacles = self.scenario.obstacles()
        self._obstacle_owner = self._owners()
        self.suitable_targets = self._suitable_targets()
        if self.task is not None and not self.suitable_targets[self.task]:
            raise ValueError(
                f"task={self.task!r} needs a {TASK_TARGET_TYPE[self.task]} component, but scenario "
                f"{self.scenario.name!r} has none suitable; tasks available: "
                f"{[t for t in TASK_CODES if self.suitable_targets[t]]}"
            )
        self.unreachable_targets = self._drop_unreachable_targets()
        self.available_tasks = tuple(t for t in TASK_CODES if self.suitable_targets[t])
        if self.task is not None and not self.suitable_targets[self.task]:
            raise ValueError(
                f"task={self.task!r}: no start pose within spawn_distance={self.spawn_distance} of "
                f"{self.unreachable_targets[self.task]} in scenario {self.scenario.name!r} has clearance and a "
                f"clear approach; widen spawn_distance or give the target room; tasks available: "
                f"{list(self.available_tasks)}"
            )
        if not self.available_tasks:
            raise ValueError(f"scenario {self.scenario.name!r} has no component any task can be done on "
                             f"(reachable from a start within spawn_distance={self.spawn_distance})")
        self._cand_ids = tuple(self.semantic_map.ids)
        self._cand_types = tuple(self.semantic_map.types)

        # -- spaces ----------------------------------------------------------------------
        xmin, ymin, xmax, ymax = self.scenario.bounds
        vmax, wmax = 2.0 * self.max_linear_speed, 2.0 * self.max_angular_speed
        self.action_space = spaces.Box(-1.0, 1.0, (3,), np.float32)
        self.observation_space = spaces.Dict(
            {
                "laser": spaces.Box(0.0, self.laser_range, (n_beams,), np.float32),
                "velocity": spaces.Box(np.array([-vmax, -vmax, -wmax], np.float32),
                                       np.array([vmax, vmax, wmax], np.float32)),
                "pose": spaces.Box(np.array([xmin - 1.0, ymin - 1.0, -math.pi], np.float32),
                                   np.array([xmax + 1.0, ymax + 1.0, math.pi], np.float32)),
                "last_command": spaces.Box(-1.0, 1.0, (3,), np.float32),
            }
        )
        self._vel_bound = np.array([vmax, vmax, wmax])
        self._pose_low = self.observation_space["pose"].low.astype(np.float64)
        self._pose_high = self.observation_space["pose"].high.astype(np.float64)

        self._renderer: mujoco.Renderer | None = None
        self._bind_views()
        self._last_cmd = np.zeros(3)
        self._last_obs: dict[str, np.ndarray] | None = None
        self._task_state = None
        self._target: Component | None = None
        self._phi = 0.0
        self._success = False
        self._warnings = 0
        self._physics_error = ""
        self._last_pose = np.zeros(3)

    def _check_drive_limits(self) -> None:
        """The drives' ``ctrlrange`` bounds the world-frame velocity; a diagonal command needs
        sqrt(2) x ``max_linear_speed`` on one axis, so faster settings would be cut silently."""
        lim = self.model.actuator_ctrlrange
        ids = [self.model.actuator(n).id for n in ("drive_x", "drive_y", "drive_yaw")]
        v_lim = float(min(lim[ids[0], 1], -lim[ids[0], 0], lim[ids[1], 1], -lim[ids[1], 0])) / math.sqrt(2.0)
        w_lim = float(min(lim[ids[2], 1], -lim[ids[2], 0]))
        if self.max_linear_speed > v_lim + 1e-12:
            raise ValueError(f"max_linear_speed={self.max_linear_speed!r} m/s is more than the drives deliver "
                             f"diagonally (ctrlrange {v_lim * math.sqrt(2.0):g} m/s per axis); use <= {v_lim:.4g}")
        if self.max_angular_speed > w_lim + 1e-12:
            raise ValueError(f"max_angular_speed={self.max_angular_speed!r} rad/s is more than the yaw drive "
                             f"delivers; use <= {w_lim:g}")

    def _bind_views(self) -> None:
        """Views into MjData and the ray buffer used on the hot path (rebuilt after unpickling,
        where a pickled view would come back as an independent copy)."""
        self._qpos_view, self._qvel_view, self._ctrl_view = self.data.qpos, self.data.qvel, self.data.ctrl
        self._warn_counts = self.data.warning.number
        self._ray_flat = self._ray_vec.reshape(-1)
        self._ray_xy = self._ray_vec[:, :2].T  # (2, beams) view

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        for key in ("_renderer", "_qpos_view", "_qvel_view", "_ctrl_view", "_warn_counts", "_ray_flat", "_ray_xy"):
            state.pop(key, None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._renderer = None
        self._bind_views()

    # ------------------------------------------------------------------------------------
    # geometry helpers (resolved once)
    def _owners(self) -> list[str]:
        """Which component id owns each obstacle footprint (for line-of-sight checks)."""
        owners = [w.id for w in self.scenario.wall_pieces()] + [o.id for o in self.scenario.objects]
        for t in self.scenario.docking_tables:
            owners += [t.id] * 4
        return owners

    def _obstacles_except(self, component_id: str) -> list:
        return [s for s, o in zip(self._obstacles, self._obstacle_owner) if o != component_id]

    def _suitable_targets(self) -> dict[str, list[str]]:
        """Components each task can be done on: objects with room to circle them (and not part
        of a gap), walls with a free strip of ``follow_distance`` + 0.5 m along one side."""
        gap_objects = {o for g in self.scenario.gaps for o in g.objects}
        params = self.task_params
        out: dict[str, list[str]] = {t: [] for t in TASK_CODES}
        self._wall_runs: dict[str, list[np.ndarray]] = {}
        angles = np.linspace(0.0, 2 * math.pi, 48, endpoint=False)
        for c in self.semantic_map.components:
            others = self._obstacles_except(c.id)
            if c.type == "object":
                if c.id in gap_objects:
                    continue
                ring = c.shape.radius + sum(params.inspect_band) / 2.0
                pts = np.asarray(c.shape.center) + ring * np.stack([np.cos(angles), np.sin(angles)], 1)
                if np.min(clearance(others, pts)) >= ROBOT_RADIUS + 0.05:
                    out["OI"].append(c.id)
                    out["OB"].append(c.id)
            elif c.type == "wall":
                runs = self._wall_free_runs(c, others)
                self._wall_runs[c.id] = runs
                need = params.follow_distance + 0.5
                if c.length >= need and any(_longest_run(r) * 0.1 >= need for r in runs):
                    out["WF"].append(c.id)
                    out["WI"].append(c.id)
            else:
                task = {"doorway": "DC", "docking": "RD", "gap": "GC"}[c.type]
                out[task].append(c.id)
        return out

    def _drop_unreachable_targets(self) -> dict[str, list[str]]:
        """Remove from ``suitable_targets`` the targets the reset sampler finds no start pose for
        (tried once with a fixed generator of its own, cached per scenario and settings), so such
        a scenario fails at construction rather than at some reset; returns the removed ids."""
        key = (self.scenario, self.spawn_distance, self.task_params)
        try:
            unreachable = _UNREACHABLE.get(key)
        except TypeError:  # a Scenario built with unhashable values
            key, unreachable = None, None
        if unreachable is None:
            unreachable = {}
            for task in TASK_CODES:
                for target in self.suitable_targets[task]:
                    comp = self.semantic_map.components[self.semantic_map.index[target]]
                    try:
                        self._sample_start(task, comp, np.random.default_rng(0))
                    except RuntimeError:
                        unreachable.setdefault(task, []).append(target)
            if key is not None:
                if len(_UNREACHABLE) >= 64:
                    _UNREACHABLE.clear()
                _UNREACHABLE[key] = unreachable
        for task, ids in unreachable.items():
            self.suitable_targets[task] = [t for t in self.suitable_targets[task] if t not in ids]
        return {task: list(ids) for task, ids in unreachable.items()}

    def _wall_free_runs(self, c: Component, others: list) -> list[np.ndarray]:
        """For each side of wall ``c``, which points of the band strip (every 0.1 m) are free."""
        s = np.arange(-c.length / 2.0, c.length / 2.0 + 1e-9, 0.1)
        axis, normal = np.asarray(c.axis), np.asarray(c.normal)
        off = c.shape.half[1] + sum(self.task_params.follow_band) / 2.0
        runs = []
        for side in (1.0, -1.0):
            pts = np.asarray(c.shape.center) + s[:, None] * axis + side * off * normal
            runs.append(clearance(others, pts) >= ROBOT_RADIUS + 0.1)
        return runs

    # ------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"options={options!r} must be a dict with keys 'task', 'target', 'start_pose' or None")
        options = dict(options or {})
        unknown = set(options) - {"task", "target", "start_pose"}
        if unknown:
            raise ValueError(f"reset options {sorted(unknown)} are unknown; use 'task', 'target', 'start_pose'")
        task = options.get("task", self.task)
        if task is None:
            task = self.available_tasks[int(self.np_random.integers(len(self.available_tasks)))]
        task = task_code(task)
        choices = self.suitable_targets[task]
        if not choices:
            raise ValueError(f"options['task']={task!r}: scenario {self.scenario.name!r} has no suitable "
                             f"{TASK_TARGET_TYPE[task]}; tasks available: {list(self.available_tasks)}")
        target = options.get("target")
        if target is None:
            target = choices[int(self.np_random.integers(len(choices)))]
        elif target not in choices:
            raise ValueError(f"options['target']={target!r} is not a suitable {TASK_TARGET_TYPE[task]} for "
                             f"task {task!r} in scenario {self.scenario.name!r}; choose one of {choices}")
        comp = self.semantic_map.components[self.semantic_map.index[target]]
        if "start_pose" in options:
            pose = self._check_start_pose(options["start_pose"])
        else:
            pose = self._sample_start(task, comp)

        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self._qadr] = pose
        mujoco.mj_forward(self.model, self.data)
        self._warnings = 0
        self._physics_error = ""
        self._success = False
        self._last_cmd = np.zeros(3)
        self._target = comp
        self._task_state = init_task(task, comp, pose, self.task_params)
        self._task_state, self._phi, _ = update_task(self._task_state, comp, pose, 0.0, self.task_params)
        pose = self._pose()
        obs = self._observe(pose)
        info = self._info(pose, collision=False, success=False, terms={k: 0.0 for k in REWARD_TERMS})
        return obs, info

    def _check_start_pose(self, value) -> np.ndarray:
        """``options["start_pose"]``: three finite numbers, the centre inside the bounds and the
        hull (radius ``ROBOT_RADIUS``) clear of every wall, object and table leg."""
        name = "options['start_pose']"
        try:
            pose = np.array(reals(name, value, 3))
        except ValueError as exc:
            raise ValueError(f"{exc}; pass (x, y, yaw) in metres and radians") from None
        xmin, ymin, xmax, ymax = self.scenario.bounds
        if not (xmin <= pose[0] <= xmax and ymin <= pose[1] <= ymax):
            raise ValueError(f"{name}={value!r} is outside the bounds {self.scenario.bounds} of scenario "
                             f"{self.scenario.name!r}; start inside them")
        gaps = [float(shape.signed_distance(pose[:2])) for shape in self._obstacles]
        k = int(np.argmin(gaps)) if gaps else 0
        if gaps and gaps[k] < ROBOT_RADIUS:
            raise ValueError(f"{name}={value!r} puts the robot (radius {ROBOT_RADIUS} m) into "
                             f"{self._obstacle_owner[k]!r} ({float(gaps[k]):.3f} m from its surface); start "
                             f"at least {ROBOT_RADIUS} m from every wall, object and table leg")
        return pose

    def _sample_start(self, task: str, comp: Component, rng: np.random.Generator | None = None) -> np.ndarray:
        rng = self.np_random if rng is None else rng
        xmin, ymin, xmax, ymax = self.scenario.bounds
        dmin, dmax = self.spawn_distance
        others = self._obstacles_except(comp.id)
        for _ in range(40):
            pts = rng.uniform((xmin, ymin), (xmax, ymax), size=(256, 2))
            # a vectorised, slightly wider distance pre-filter (the exact test follows), then clearance
            tps = (np.broadcast_to(np.asarray(comp.point, dtype=float), pts.shape) if comp.point is not None
                   else comp.shape.nearest_point(pts))
            approx = np.hypot(tps[:, 0] - pts[:, 0], tps[:, 1] - pts[:, 1])
            cand = pts[(approx >= dmin - 1e-6) & (approx <= dmax + 1e-6)]
            if len(cand):
                cand = cand[clearance(self._obstacles, cand) >= ROBOT_RADIUS + 0.2]
            for p in cand:
                target_pt = self.semantic_map.target_point_map(comp.id, p)
                d = float(np.linalg.norm(target_pt - p))
                if not dmin <= d <= dmax:
                    continue
                if self._start_ok(task, comp, p, target_pt, others):
                    yaw = float(rng.uniform(-math.pi, math.pi))
                    return np.array([p[0], p[1], yaw])
        raise RuntimeError(
            f"could not find a start pose for task {task!r} on {comp.id!r} in scenario "
            f"{self.scenario.name!r} with spawn_distance={self.spawn_distance}; widen spawn_distance"
        )

    def _start_ok(self, task: str, comp: Component, p, target_pt, others) -> bool:
        need = ROBOT_RADIUS + 0.05
        if task in ("DC", "GC"):
            c, n = np.asarray(comp.point), np.asarray(comp.normal)
            if abs(float(n @ (p - c))) < 0.8:
                return False
            # aligned approach: straight to a point 0.6 m before the opening, then through
            side = 1.0 if float(n @ (p - c)) >= 0 else -1.0
            pre = c + side * 0.6 * n
            return (segment_clearance(self._obstacles, p, pre) >= need
                    and segment_clearance(self._obstacles, pre, c - side * 0.8 * n) >= need)
        if task == "RD":
            c, a = np.asarray(comp.point), np.asarray(comp.axis)
            pre = min((c + a, c - a), key=lambda q: float(np.linalg.norm(q - p)))
            return (segment_clearance(self._obstacles, p, pre) >= need
                    and bool(clearance(self._obstacles, pre) >= need + 0.1))
        if task in ("WF", "WI"):
            s = float(np.asarray(comp.axis) @ (p - np.asarray(comp.shape.center)))
            side = 0 if float(np.asarray(comp.normal) @ (p - np.asarray(comp.shape.center))) >= 0 else 1
            runs = self._wall_runs[comp.id][side]
            k = int(round((s + comp.length / 2.0) / 0.1))
            if not 0 <= k < len(runs) or not runs[k]:
                return False
            need_k = int(math.ceil((self.task_params.follow_distance + 0.3) / 0.1))
            fwd = k + need_k < len(runs) and bool(runs[k:k + need_k + 1].all())
            bwd = k - need_k >= 0 and bool(runs[k - need_k:k + 1].all())
            if not (fwd or bwd):
                return False
        # objects and walls: a clear straight approach to the target point
        u = target_pt - p
        dist = float(np.linalg.norm(u))
        end = p + u * max(0.0, (dist - 0.6) / max(dist, 1e-9))
        return segment_clearance(others, p, end) >= need and segment_clearance(self._obstacles, p, end) >= need

    # ------------------------------------------------------------------------------------
    def step(self, action):
        if self._task_state is None:
            raise RuntimeError("call reset() before step()")
        if self._physics_error:
            raise RuntimeError(f"step() after a physics error ({self._physics_error}) truncated the episode; "
                               "call reset() first")
        fast = type(action) is np.ndarray and action.shape == (3,) and action.dtype.char in "efd"
        if fast:  # the hot path: what check_action checks and the clip, on Python floats
            a0, a1, a2 = action.tolist()
            fast = math.isfinite(a0) and math.isfinite(a1) and math.isfinite(a2)
        if fast:
            u = np.array([min(max(a0, -1.0), 1.0), min(max(a1, -1.0), 1.0), min(max(a2, -1.0), 1.0)])
        else:  # anything else, or NaN / inf: check_action raises the contract's errors
            u = check_action(action, self.action_space, "IndoorTeleopEnv")
            u = np.minimum(np.maximum(u, -1.0), 1.0)
        collided = self._advance(u)
        physics_error = self._check_physics()
        if physics_error:
            return self._physics_failure(physics_error, u, collided)

        pose = self._pose()
        qv, (ix, iy, _) = self._qvel_view, self._vadr_t
        speed = float(np.hypot(qv[ix], qv[iy]))
        self._task_state, phi, success = update_task(self._task_state, self._target, pose, speed, self.task_params)
        newly = success and not self._success
        self._success = success
        terms = {
            "progress": min(max(self.progress_scale * (phi - self._phi), -1.0), 1.0),
            "collision": -self.collision_penalty if collided else 0.0,
            "time": -self.time_penalty,
            "success": self.success_bonus if newly else 0.0,
        }
        self._phi = phi
        reward = float(sum(terms.values()))
        obs = self._observe(pose)
        info = self._info(pose, collision=collided, success=success, terms=terms)
        info["u_exec"] = u.copy()  # the command applied this step (after clipping)
        return obs, reward, bool(success), False, info

    def _advance(self, u: np.ndarray) -> bool:
        """The physics of one control step for the clipped command ``u``: each substep rotates
        the joystick into the world frame with the current yaw. Returns whether the robot
        touched anything. Only this env's MjData is touched (the vector env runs it in threads:
        ``mj_step`` releases the GIL)."""
        vx, vy = u[0] * self.max_linear_speed, u[1] * self.max_linear_speed
        wz = u[2] * self.max_angular_speed
        m, d = self.model, self.data
        qpos, ctrl, qyaw = self._qpos_view, self._ctrl_view, self._qadr_t[2]
        collided = False
        for _ in range(self.n_substeps):
            yaw = qpos[qyaw]
            c, s = math.cos(yaw), math.sin(yaw)
            ctrl[0] = c * vx - s * vy
            ctrl[1] = s * vx + c * vy
            ctrl[2] = wz
            mujoco.mj_step(m, d)
            if d.ncon and not collided:
                collided = bool((d.contact.dist[: d.ncon] < 1e-4).any())
        self._last_cmd = u
        return collided

    def _physics_failure(self, physics_error: str, u: np.ndarray, collided: bool):
        """MuJoCo may have reset the state: report from the last valid step and truncate."""
        self._physics_error = physics_error
        obs = {k: v.copy() for k, v in self._last_obs.items()}
        terms = {k: 0.0 for k in REWARD_TERMS}
        info = self._info(self._last_pose, collision=collided, success=False, terms=terms)
        info["physics_error"] = physics_error
        info["u_exec"] = u.copy()
        return obs, 0.0, False, True, info

    def _check_physics(self) -> str:
        if not math.isfinite(sum(self._qpos_view.tolist()) + sum(self._qvel_view.tolist())):  # any NaN or inf
            return "non-finite state"
        counts = self._warn_counts
        n = sum(counts.tolist())
        if n > self._warnings:
            self._warnings = n
            bad = [mujoco.mjtWarning(i).name for i in np.flatnonzero(counts)]
            return f"MuJoCo warning(s) {bad}"
        return ""

    # ------------------------------------------------------------------------------------
    def _pose(self) -> np.ndarray:
        q = self._qpos_view.tolist()
        qx, qy, qyaw = self._qadr_t
        return np.array([q[qx], q[qy], (q[qyaw] + math.pi) % (2.0 * math.pi) - math.pi])

    def _observe(self, pose: np.ndarray) -> dict[str, np.ndarray]:
        # The laser origin follows from the joint positions (the robot is the only moving
        # body), so the lagging xpos after mj_step does not matter: no mj_kinematics needed.
        c, s = math.cos(pose[2]), math.sin(pose[2])
        laser = self._cast(pose, c, s).clip(0.0, self.laser_range).astype(np.float32)
        qv, (ix, iy, iw) = self._qvel_view, self._vadr_t
        vx, vy = c * qv[ix] + s * qv[iy], c * qv[iy] - s * qv[ix]
        vb = self._vel_bound
        obs = {
            "laser": laser,
            "velocity": np.array([min(max(vx, -vb[0]), vb[0]), min(max(vy, -vb[1]), vb[1]),
                                  min(max(qv[iw], -vb[2]), vb[2])], np.float32),
            "pose": np.array([min(max(pose[0], self._pose_low[0]), self._pose_high[0]),
                              min(max(pose[1], self._pose_low[1]), self._pose_high[1]), pose[2]], np.float32),
            "last_command": self._last_cmd.astype(np.float32),
        }
        self._last_obs = obs
        self._last_pose = pose
        return obs

    def _cast(self, pose: np.ndarray, c: float, s: float) -> np.ndarray:
        """The laser ranges (noisy, before clipping) at ``pose`` with heading cos/sin ``c, s``:
        one ``mj_multiRay`` (it releases the GIL), then this env's noise stream."""
        pnt = self._ray_pnt
        pnt[0], pnt[1] = pose[0], pose[1]
        rot = self._rot  # the beam directions rotated by the heading (see __init__)
        np.multiply(self._beam_cs, c, out=rot[0])
        np.multiply(self._beam_sc, s, out=rot[1])
        np.add(rot[0], rot[1], out=self._ray_xy)
        mujoco.mj_multiRay(self.model, self.data, pnt, self._ray_flat, self._geomgroup, 1,
                           self._robot_body, self._ray_geom, self._ray_dist, None, len(self._ray_dist),
                           self.laser_range)
        ranges = self._ray_dist
        # no return within range: no hit (-1), or a hit beyond it, which mj_multiRay reports for
        # some geoms and not for others (those its range cut leaves out)
        ranges[(ranges < 0.0) | (ranges > self.laser_range)] = self.laser_range
        if self.laser_noise_std > 0:
            noise = self._noise
            self.np_random.standard_normal(out=noise)  # the draws of normal(0, std), without the + 0.0
            noise *= self.laser_noise_std
            ranges += noise
        return ranges

    def candidates(self, pose: np.ndarray | None = None, points_map: np.ndarray | None = None) -> dict[str, Any]:
        """Every semantic component's target point in the robot frame and its distance."""
        pose = self._pose() if pose is None else pose
        return {"ids": self._cand_ids, "types": self._cand_types,
                **_candidate_arrays(self.semantic_map, pose, points_map)}

    def _info(self, pose: np.ndarray, *, collision: bool, success: bool, terms: dict) -> dict[str, Any]:
        comp = self._target
        st = self._task_state
        # the target's point now; every candidate's (a fifth of a step) when the info is read
        x, y, yaw = pose.tolist()
        px, py = self.semantic_map.target_point_xy(self.semantic_map.index[comp.id], x, y)
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = px - x, py - y  # to_robot_frame's arithmetic
        candidates = LazyDict((("ids", self._cand_ids), ("types", self._cand_types)),
                              partial(_candidate_arrays, self.semantic_map, pose))
        return {
            "intent": {
                "task": st.task,
                "target": comp.id,
                "target_type": comp.type,
                "target_point": np.array([dx * c + dy * s, dy * c + dx * -s]),
                "target_point_map": np.array([px, py]),
            },
            "candidates": candidates,
            "collision": bool(collision),
            "success": bool(success),
            "reward_terms": terms,
            "task_progress": float(st.progress),
        }

    # ------------------------------------------------------------------------------------
    # the intent contract (sa_gym.wrappers.IntentObservation): the hidden intent of info as
    # observation entries, for agents that play the human
    @staticmethod
    def intent_spaces(target_range: float) -> dict[str, spaces.Box]:
        """``intent_task`` (one-hot over :data:`TASK_CODES`) and ``intent_target`` (the target
        point in the robot frame, m, clipped to ``[-target_range, target_range]``)."""
        return {"intent_task": spaces.Box(0.0, 1.0, (len(TASK_CODES),), np.float32),
                "intent_target": spaces.Box(-target_range, target_range, (2,), np.float32)}

    @staticmethod
    def encode_intent(info: Mapping[str, Any], target_range: float) -> dict[str, np.ndarray]:
        """The :meth:`intent_spaces` entries of ``info["intent"]``."""
        intent = info["intent"]
        onehot = np.zeros(len(TASK_CODES), np.float32)
        onehot[TASK_CODES.index(intent["task"])] = 1.0
        return {"intent_task": onehot,
                "intent_target": np.clip(intent["target_point"], -target_range, target_range).astype(np.float32)}

    # ------------------------------------------------------------------------------------
    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._task_state is None:
            raise RuntimeError("call reset() before render(): there is no episode to draw yet")
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(self.model, self.height, self.width)
            except Exception as exc:  # no OpenGL platform
                raise RuntimeError(
                    f"offscreen rendering failed ({exc}); on a headless machine set MUJOCO_GL=egl "
                    "(or osmesa after `apt-get install libosmesa6`) before importing mujoco"
                ) from exc
        mujoco.mj_kinematics(self.model, self.data)  # poses lag one substep after mj_step
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()


def _candidate_arrays(smap: SemanticMap, pose: np.ndarray, points_map: np.ndarray | None = None) -> dict[str, Any]:
    """``points`` (M, 2) and ``distances`` (M,) of ``info["candidates"]`` at ``pose``."""
    if points_map is None:
        points_map = smap.target_points_map(pose[:2])
    pts = to_robot_frame(points_map, pose)
    return {"points": pts, "distances": np.hypot(pts[:, 0], pts[:, 1])}


def _longest_run(mask: np.ndarray) -> int:
    best = cur = 0
    for v in mask:
        cur = cur + 1 if v else 0
        best = max(best, cur)
    return best


__all__ = ["IndoorTeleopEnv", "REWARD_TERMS"]
