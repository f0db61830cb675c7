"""``ExcavatorTruckLoadingEnv``: a 1/14-scale excavator loads a dump truck from a soil pile."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from sa_gym.envs._contract import check_action
from sa_gym.envs._params import choice, flag, integer, params, real
from sa_gym.envs.excavator.counters import CounterConfig, PerformanceCounters
from sa_gym.envs.excavator.model import (
    ACTUATOR_NAMES,
    ARM_COLLISION_GEOMS,
    JOINT_NAMES,
    TRUCK_COLLISION_GEOMS,
    ExcavatorGeometry,
    HydraulicsParams,
    ModelParams,
    SceneLayout,
    actuator_bounds,
    build_model,
)
from sa_gym.envs.excavator.phases import (
    DUMP,
    KEY_POSE_NAMES,
    LOWER,
    PHASES,
    SWING_BACK,
    PhaseParams,
    key_poses_joint,
    key_poses_task,
    next_phase,
    pose_reached,
    wrap_angle,
)
from sa_gym.envs.excavator.soil import BedRegion, SoilParams, SoilState, soil_step

MAX_CONTROL_DT = 1.0  #: s; longer steps are no longer lever control
MAX_SUBSTEPS = 1000  #: physics steps per control step (control_dt / timestep)
MAX_IMAGE_SIZE = 8192
MAX_REWARD_WEIGHT = 1e6  #: sums of reward terms stay finite
#: per-reset variation with ``randomize_scene``: pile height, pile distance (m), pile angle (rad),
#: truck position (m, per axis), each uniform in +-value
_SCENE_JITTER = (0.01, 0.02, 0.08, 0.02)
_BAD_PHYSICS = (
    ("bad qpos", mujoco.mjtWarning.mjWARN_BADQPOS),
    ("bad qvel", mujoco.mjtWarning.mjWARN_BADQVEL),
    ("bad qacc", mujoco.mjtWarning.mjWARN_BADQACC),
)


class ExcavatorTruckLoadingEnv(gym.Env):
    r"""
    ## Description
    A 1/14-scale 345-class hydraulic excavator (the paper's Wedico 345D model, four joints:
    swing, boom, stick, bucket) loads a dump truck from a soil pile in front of it, driven like
    the paper's RC transmitter: four levers command the joint velocities through a first-order
    hydraulic lag. The task is to load the truck in ``n_cycles`` loading cycles (dig, lift,
    swing to the truck, dump, swing back, lower). Soil is analytic (bucket fill, pile height,
    truck load, spills; :mod:`sa_gym.envs.excavator.soil`); the ground and the truck are solid
    and touching them with the arm counts as a collision. The model and its sources are
    described in :mod:`sa_gym.envs.excavator.model`.

    ## Action Space
    `Box(-1, 1, (4,), float32)`: the transmitter levers. Lever ``j`` commands the joint
    velocity ``u_j * max_speed_j``, lagged by ``tau = 0.15 s``. Finite out-of-range values are
    clipped to [-1, 1]; a wrong shape or a NaN/inf raises ``ValueError``, bool, complex or
    string values raise ``TypeError`` (they are not coerced).

    | Num | Lever  | Positive direction       | Joint (XML) | Actuator (XML) | Unit at +1                |
    |-----|--------|--------------------------|-------------|----------------|---------------------------|
    | 0   | swing  | counter-clockwise (left) | swing       | swing_motor    | 0.9 rad/s                 |
    | 1   | boom   | up                       | boom        | boom_valve     | 0.6 rad/s                 |
    | 2   | stick  | out (away from the cab)  | stick       | stick_valve    | 0.7 rad/s                 |
    | 3   | bucket | open (dump)              | bucket      | bucket_valve   | 1.2 rad/s                 |

    ## Observation Space
    A flat `Dict` of `float32` Boxes (keys sorted):

    | Key            | Shape | Content                                                       | Unit       |
    |----------------|-------|---------------------------------------------------------------|------------|
    | actuator_pos   | (4,)  | swing motor angle; boom, stick, bucket cylinder lengths       | rad, m     |
    | bucket_angle   | (1,)  | bucket (pin -> edge) angle to the horizontal, arm plane       | rad        |
    | bucket_fill    | (1,)  | soil in the bucket, fraction of its capacity, in [0, 1]       | -          |
    | end_effector   | (3,)  | bucket pin ``(h, r, theta)`` in the base frame (paper Fig. 3) | m, m, rad  |
    | joint_pos      | (4,)  | swing, boom, stick, bucket angles (clipped to their ranges)   | rad        |
    | joint_vel      | (4,)  | their velocities (clipped to +-2 max_speed)                   | rad/s      |
    | truck_load     | (1,)  | soil in the truck, in bucket capacities (clipped to 20)       | -          |

    Bounds are the joint ranges and the ranges they imply; values are clipped into the boxes.
    The paper's *input* is ``end_effector`` + ``bucket_angle``; its *observation* is
    ``actuator_pos``.

    ## Info
    ``phase`` (ground truth, hidden from learners: one of ``dig, lift, swing_to_truck, dump,
    swing_back, lower``), ``phase_index``, ``cycle`` (completed cycles), ``target_pose`` and
    ``target_joint_pos`` (the key pose the phase heads for, task and joint space), ``key_poses``
    / ``key_poses_task`` (``(6, 4)``, rows in ``KEY_POSE_NAMES`` order),
    ``collision`` (bool: the arm touches ground or truck this step, as the indoor envs' bool),
    ``contacts`` (``{"ground": bool, "truck": bool}``, which of them), ``spill`` (spill event this
    step), ``spilled`` / ``truck_load`` (bucket capacities), ``counters`` (see
    :mod:`sa_gym.envs.excavator.counters`: completion time, actions, erroneous actions, per
    cycle), ``reward_terms``, ``success``, ``time``; ``physics_error`` only when the simulation
    blew up; after ``step`` also ``u_exec``, the levers applied (float64, clipped to [-1, 1]).

    ## Rewards
    ``reward == sum(info["reward_terms"].values())``, terms in this order:

    - ``dig``: ``w_dig`` x net bucket capacities dug this step: dug minus poured back onto the
      pile (default 1), so digging and pouring the soil back earns nothing (without the
      subtraction an RL agent learns to farm the dig reward instead of loading the truck);
    - ``load``: ``w_load`` x capacities poured into the truck (default 10);
    - ``spill``: ``-w_spill`` x capacities spilled on the ground (default 5);
    - ``collision``: ``-w_collision`` per step with the arm touching truck or ground (0.1);
    - ``control``: ``-w_control * ||u||^2`` (0.001);
    - ``success``: ``success_bonus`` on the step the load target is reached (10).

    ## Starting State
    The arm is at the ``above_pile`` key pose (over the far side of the pile, bucket open for
    digging, phase ``lower``) plus ``U(-start_noise, start_noise)`` rad per joint, at rest. With
    ``randomize_scene`` the pile height (+-0.01 m around 0.14 m), distance (+-0.02 m around
    0.5 m) and direction (+-0.08 rad) and the truck position (+-0.02 m) vary with the seed.

    ## Episode End
    ### Termination
    On success (with ``terminate_on_success``): a cycle is completed (the bucket is empty
    after a dump) and the truck load has reached ``load_target = n_cycles * load_per_cycle``
    bucket capacities; ``info["success"]`` stays true from then on.
    ### Truncation
    By the `TimeLimit` of the registration (3000 steps = 300 s at 10 Hz), or at once when the
    physics becomes invalid (NaN/inf or MuJoCo's bad-state warnings): then
    ``info["physics_error"]`` names the problem and a copy of the last valid observation is
    returned; the next ``step`` raises ``RuntimeError`` until ``reset``. ``step`` or ``render``
    before ``reset`` raise ``RuntimeError``; ``reset`` takes no options (any key raises
    ``ValueError``).

    ## Arguments
    ```python
    gym.make("sa_gym/ExcavatorTruckLoading-v0", n_cycles=2, render_mode="rgb_array")
    ```

    | Parameter              | Type        | Default      | Description                                         |
    |------------------------|-------------|--------------|-----------------------------------------------------|
    | `n_cycles`             | int         | `2`          | loading cycles the task asks for                    |
    | `load_per_cycle`       | float       | `0.6`        | load target per cycle (bucket capacities)           |
    | `control_dt`           | float       | `0.1`        | seconds per step (10 Hz)                            |
    | `timestep`             | float       | `0.02`       | MuJoCo step; `control_dt` must be a multiple        |
    | `randomize_scene`      | bool        | `True`       | vary pile and truck with the seed                   |
    | `start_noise`          | float       | `0.05`       | rad, initial joint perturbation                     |
    | `terminate_on_success` | bool        | `True`       | terminate when the load target is reached           |
    | `w_dig`, `w_load`, `w_spill`, `w_collision`, `w_control`, `success_bonus` | float | see Rewards | reward weights |
    | `geometry`, `hydraulics`, `layout` | dataclasses | defaults | :mod:`~sa_gym.envs.excavator.model` |
    | `soil`, `phase_params`, `counter_config` | dataclasses | defaults | soil, phase, counter constants |
    | `render_mode`          | str or None | `None`       | `"rgb_array"` (offscreen `mujoco.Renderer`)         |
    | `width`, `height`      | int         | `480`        | image size                                          |
    | `camera`               | str         | `"overview"` | `"overview"` or `"operator"`                        |

    Every number is checked (``sa_gym.envs._params``): NumPy scalars are accepted, bools and
    strings raise ``TypeError``, NaN/inf and out-of-range values ``ValueError`` naming the
    argument (reward weights within +-1e6, ``control_dt`` in (0, 1] s, ``timestep`` in
    (0, 0.05] s, ``width``/``height`` 1..8192 pixels; the flags take only ``True``/``False``).
    The dataclass arguments also take a dict of their fields (unknown keys are refused), as
    ``--env-kwargs`` JSON gives them.

    ## Version History
    * v0: initial version.
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        n_cycles: int = 2,
        load_per_cycle: float = 0.6,
        control_dt: float = 0.1,
        timestep: float = 0.02,
        randomize_scene: bool = True,
        start_noise: float = 0.05,
        terminate_on_success: bool = True,
        w_dig: float = 1.0,
        w_load: float = 10.0,
        w_spill: float = 5.0,
        w_collision: float = 0.1,
        w_control: float = 0.001,
        success_bonus: float = 10.0,
        geometry: ExcavatorGeometry | None = None,
        hydraulics: HydraulicsParams | None = None,
        layout: SceneLayout | None = None,
        soil: SoilParams | None = None,
        phase_params: PhaseParams | None = None,
        counter_config: CounterConfig | None = None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera: str = "overview",
    ) -> None:
        self.n_cycles = integer("n_cycles", n_cycles, low=1, fix="loading cycles")
        load_per_cycle = real("load_per_cycle", load_per_cycle, low=0.0, high=1.0, low_open=True,
                              fix="bucket capacities")
        timestep = real("timestep", timestep, low=0.0, high=0.05, low_open=True, fix="seconds")
        self.control_dt = real("control_dt", control_dt, low=0.0, high=MAX_CONTROL_DT, low_open=True,
                               fix="seconds per step")
        ratio = self.control_dt / timestep  # inf for a denormal timestep
        n_sub = round(ratio) if ratio <= MAX_SUBSTEPS + 1 else MAX_SUBSTEPS + 1
        if not 1 <= n_sub <= MAX_SUBSTEPS or abs(n_sub * timestep - self.control_dt) > 1e-9:
            raise ValueError(
                f"control_dt={control_dt} must be a positive multiple of timestep={timestep} (1 to {MAX_SUBSTEPS} "
                "physics steps per control step); e.g. control_dt=0.1 with timestep=0.02"
            )
        self.render_mode = choice("render_mode", render_mode, (None, *self.metadata["render_modes"]))
        self.start_noise = real("start_noise", start_noise, low=0.0, fix="rad") + 0.0  # -0.0 -> 0.0
        self.load_target = self.n_cycles * load_per_cycle
        self.randomize_scene = flag("randomize_scene", randomize_scene)
        self.terminate_on_success = flag("terminate_on_success", terminate_on_success)
        self._w = tuple(real(name, v, low=-MAX_REWARD_WEIGHT, high=MAX_REWARD_WEIGHT) for name, v in (
            ("w_dig", w_dig), ("w_load", w_load), ("w_spill", w_spill), ("w_collision", w_collision),
            ("w_control", w_control), ("success_bonus", success_bonus)))
        self.geometry = params("geometry", geometry, ExcavatorGeometry)
        self.hydraulics = params("hydraulics", hydraulics, HydraulicsParams)
        self.nominal_layout = params("layout", layout, SceneLayout)
        self.soil_params = params("soil", soil, SoilParams)
        self.phase_params = params("phase_params", phase_params, PhaseParams)
        counter_config = params("counter_config", counter_config, CounterConfig)
        self.width = integer("width", width, low=1, high=MAX_IMAGE_SIZE, fix="pixels")
        self.height = integer("height", height, low=1, high=MAX_IMAGE_SIZE, fix="pixels")
        self.camera = choice("camera", camera, ("overview", "operator"))
        self.metadata = {"render_modes": ["rgb_array"], "render_fps": max(1, int(round(1.0 / self.control_dt)))}

        if self.randomize_scene:  # the extremes of the per-reset variation must be valid layouts too
            jh, jd, _, jt = _SCENE_JITTER
            lay, tp = self.nominal_layout, self.nominal_layout.truck_pos
            for sign in (-1.0, 1.0):
                try:
                    replace(lay, pile_height=lay.pile_height + sign * jh, pile_distance=lay.pile_distance + sign * jd,
                            truck_pos=(tp[0] + sign * jt, tp[1] + sign * jt))
                except ValueError as exc:
                    raise ValueError(f"layout={lay!r} with randomize_scene=True: the seeded variation (pile height "
                                     f"+-{jh}, distance +-{jd}, truck +-{jt} m) leaves the valid range ({exc}); move "
                                     "the layout away from the limit or pass randomize_scene=False") from None
        try:
            self.model = build_model(ModelParams(self.geometry, self.hydraulics, self.nominal_layout, timestep))
        except ValueError as exc:  # MuJoCo's compiler refuses a degenerate element
            raise ValueError(f"the excavator model does not compile with geometry={self.geometry!r}, "
                             f"layout={self.nominal_layout!r}: {exc}; change the degenerate dimension") from None
        self.model.vis.global_.offwidth = max(self.width, self.model.vis.global_.offwidth)
        self.model.vis.global_.offheight = max(self.height, self.model.vis.global_.offheight)
        self.data = mujoco.MjData(self.model)
        self._n_sub = int(n_sub)

        # names -> ids, once
        m = self.model
        self._qadr = [int(m.jnt_qposadr[m.joint(n).id]) for n in JOINT_NAMES]
        self._act = [m.actuator(n).id for n in ACTUATOR_NAMES]
        if self._qadr != [0, 1, 2, 3] or self._act != [0, 1, 2, 3]:
            raise RuntimeError("excavator model: joints/actuators are expected in JOINT_NAMES order")
        self._geom_kind = np.zeros(m.ngeom, dtype=np.int8)  # 1 ground, 2 truck, 3 arm
        self._geom_kind[m.geom("ground").id] = 1
        for n in TRUCK_COLLISION_GEOMS:
            self._geom_kind[m.geom(n).id] = 2
        for n in ARM_COLLISION_GEOMS:
            self._geom_kind[m.geom(n).id] = 3
        self._gk = self._geom_kind.tolist()
        self._truck_body = m.body("truck").id
        self._pile_geom = m.geom("pile").id
        self._bucket_soil_geom = m.geom("bucket_soil").id
        self._truck_soil_geom = m.geom("truck_soil").id
        self._warn_idx = [(name, int(w)) for name, w in _BAD_PHYSICS]
        self._warn_structs = [self.data.warning[w] for _, w in self._warn_idx]  # live views

        # spaces
        g, hy = self.geometry, self.hydraulics
        rng = g.joint_ranges
        self._q_lo, self._q_hi = rng[:, 0].tolist(), rng[:, 1].tolist()
        self._v_max = [2.0 * v for v in hy.max_speed]
        a_lo, a_hi = actuator_bounds(g)
        a_lo[0], a_hi[0] = rng[0, 0], rng[0, 1]
        reach = g.boom_foot_x + g.boom_length + g.stick_length
        self._ee_lo = (g.boom_foot_z - g.boom_length - g.stick_length, 0.0, float(rng[0, 0]))
        self._ee_hi = (g.boom_foot_z + g.boom_length + g.stick_length, reach, float(rng[0, 1]))
        self._beta_lo, self._beta_hi = float(rng[1:, 0].sum()), float(rng[1:, 1].sum())
        self._load_max = 20.0
        f32 = np.float32

        def box(lo, hi):
            return spaces.Box(np.asarray(lo, dtype=f32), np.asarray(hi, dtype=f32), dtype=f32)

        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=f32)
        self.observation_space = spaces.Dict({
            "actuator_pos": box(a_lo, a_hi),
            "bucket_angle": box([self._beta_lo], [self._beta_hi]),
            "bucket_fill": box([0.0], [1.0]),
            "end_effector": box(self._ee_lo, self._ee_hi),
            "joint_pos": box(self._q_lo, self._q_hi),
            "joint_vel": box([-v for v in self._v_max], self._v_max),
            "truck_load": box([0.0], [self._load_max]),
        })
        # hot path: one clip of a flat float32 buffer (keys in sorted order, see _observe)
        sp = self.observation_space.spaces
        self._obs_lo = np.concatenate([sp[k].low for k in sorted(sp)])
        self._obs_hi = np.concatenate([sp[k].high for k in sorted(sp)])
        # cylinder length L(q) = sqrt(s - p cos(c - q)) (model.cylinder_length, constants folded)
        self._cyl = []
        for base, rod in ((g.boom_cylinder_base, g.boom_cylinder_rod),
                          (g.stick_cylinder_base, g.stick_cylinder_rod),
                          (g.bucket_cylinder_base, g.bucket_cylinder_rod)):
            a, b = math.hypot(*base), math.hypot(*rod)
            self._cyl.append((a * a + b * b, 2 * a * b,
                              math.atan2(base[1], base[0]) - math.atan2(rod[1], rod[0])))

        self._renderer = None
        self._counters = PerformanceCounters(counter_config)
        self._last_obs = None
        self._physics_error = None
        self.layout = self.nominal_layout
        self.soil = None

    # ------------------------------------------------------------------ gym API

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options is not None and not isinstance(options, Mapping):
            raise TypeError(f"options={options!r} must be None or a dict (the excavator takes no reset options)")
        if options:
            raise ValueError(f"reset options {sorted(map(str, options))} are unknown: the excavator takes no "
                             "reset options; set the scene with the constructor (layout, randomize_scene, "
                             "start_noise) and pass options=None")
        rng = self.np_random
        lay = self.nominal_layout
        if self.randomize_scene:
            tp = lay.truck_pos
            jh, jd, ja, jt = _SCENE_JITTER
            lay = replace(
                lay,
                pile_height=lay.pile_height + float(rng.uniform(-jh, jh)),
                pile_distance=lay.pile_distance + float(rng.uniform(-jd, jd)),
                pile_angle=lay.pile_angle + float(rng.uniform(-ja, ja)),
                truck_pos=(tp[0] + float(rng.uniform(-jt, jt)),
                           tp[1] + float(rng.uniform(-jt, jt))),
            )
        self.layout = lay
        m, d = self.model, self.data
        m.body_pos[self._truck_body] = [lay.truck_pos[0], lay.truck_pos[1], 0.0]
        m.body_quat[self._truck_body] = [math.cos(lay.truck_yaw / 2), 0, 0, math.sin(lay.truck_yaw / 2)]
        px, py = lay.pile_center
        self.soil = SoilState(px, py, lay.pile_radius, lay.pile_height)
        self._bed = BedRegion(lay.truck_pos[0], lay.truck_pos[1], lay.truck_yaw,
                              lay.bed_half_length, lay.bed_half_width, lay.bed_floor, lay.bed_top)
        self._truck_sign = 1.0 if wrap_angle(lay.truck_angle - lay.pile_angle) >= 0 else -1.0
        self._update_key_poses()

        mujoco.mj_resetData(m, d)
        q0 = self._key_q[4] + rng.uniform(-self.start_noise, self.start_noise, size=4)
        d.qpos[:] = np.clip(q0, self._q_lo, self._q_hi)
        mujoco.mj_forward(m, d)
        self._warn_count = [int(d.warning[w].number) for _, w in self._warn_idx]

        self._phase = LOWER
        self._cycle = 0
        self._success = False
        self._physics_error = None
        self._counters.reset()
        self._contact = [False, False]
        q = d.qpos.tolist()
        self._tip_prev = self._arm_points(q)[1]
        obs = self._observe(q, d.qvel.tolist())
        self._last_obs = obs
        info = self._info(q, {"dig": 0.0, "load": 0.0, "spill": 0.0, "collision": 0.0,
                              "control": 0.0, "success": 0.0}, (False, False), False)
        return obs, info

    def step(self, action):
        if self.soil is None:
            raise RuntimeError("call reset() before step()")
        u = self._check_action(action)
        if self._physics_error is not None:
            raise RuntimeError(
                f"step() after a physics error ({self._physics_error}); call reset() first"
            )
        return self._step_clipped(u)

    def _step_clipped(self, u: list[float]):
        """``step`` after the checks, for the clipped levers ``u``. Touches only this env's
        model, data and state (the vector env runs it in threads: ``mj_step`` releases the GIL)."""
        m, d = self.model, self.data
        q_before = d.qpos.tolist()
        qd_before = d.qvel.tolist()
        if not math.isfinite(sum(q_before) + sum(qd_before)):
            return self._physics_failure("non-finite joint state before the step", u)
        t_expected = d.time + self._n_sub * m.opt.timestep
        d.ctrl[:] = u
        mujoco.mj_step(m, d, self._n_sub)
        # MuJoCo resets the data when it meets a bad qpos/qvel/qacc, and counts a warning
        w0, w1, w2 = self._warn_structs
        c0, c1, c2 = self._warn_count
        if (w0.number != c0 or w1.number != c1 or w2.number != c2
                or d.time < t_expected - 1e-6):
            return self._physics_failure(self._physics_warning(), u)
        q = d.qpos.tolist()
        qd = d.qvel.tolist()
        if not math.isfinite(sum(q) + sum(qd)):
            return self._physics_failure("non-finite joint state", u)
        pin, tip, center, beta = self._arm_points(q)
        s = self.soil
        flows = soil_step(s, self.soil_params, self._bed, tip, self._tip_prev, center, beta,
                          q[0], self.control_dt)
        self._tip_prev = tip

        # contacts: arm vs ground / truck, onsets per kind
        ground, truck = self._arm_contacts() if d.ncon else (False, False)
        new_coll = int(ground and not self._contact[0]) + int(truck and not self._contact[1])
        self._contact = [ground, truck]

        # phases (target before the update is the one the operator was steering to)
        phase_before = self._phase
        target = self._key_q_list[phase_before]
        nxt = self._key_q_list[(phase_before + 1) % 6]
        pp = self.phase_params
        offset = self._truck_sign * wrap_angle(q[0] - self.layout.pile_angle)
        phase = next_phase(
            phase_before,
            in_soil=flows.in_soil,
            fill=s.fill,
            swing_offset=offset,
            pouring_to_truck=flows.to_truck > 0.0,
            reached=pose_reached(q, target, pp.pose_tolerance),
            params=pp,
        )
        cycle_done = phase_before == DUMP and phase == SWING_BACK
        if cycle_done:
            self._cycle += 1
            self._update_key_poses()
        self._phase = phase
        newly_successful = cycle_done and (not self._success) and s.truck_load >= self.load_target
        if newly_successful:
            self._success = True
        self._counters.update(u, q_before, target, nxt, new_coll, int(flows.spill_event),
                              cycle_done, newly_successful, self.control_dt)

        w_dig, w_load, w_spill, w_coll, w_ctrl, bonus = self._w
        terms = {
            "dig": w_dig * (flows.dug - flows.returned),
            "load": w_load * flows.to_truck,
            "spill": -w_spill * flows.spilled,
            "collision": -w_coll if (ground or truck) else 0.0,
            "control": -w_ctrl * (u[0] * u[0] + u[1] * u[1] + u[2] * u[2] + u[3] * u[3]),
            "success": bonus if newly_successful else 0.0,
        }
        reward = sum(terms.values())
        obs = self._observe(q, qd)
        self._last_obs = obs
        info = self._info(q, terms, (ground, truck), flows.spill_event)
        info["u_exec"] = np.array(u, dtype=np.float64)  # the levers applied this step (after clipping)
        terminated = self._success and self.terminate_on_success
        return obs, float(reward), terminated, False, info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self.soil is None:
            raise RuntimeError("call reset() before render(): there is no episode to draw yet")
        if self._renderer is None:
            os.environ.setdefault("MUJOCO_GL", "egl")
            self._renderer = mujoco.Renderer(self.model, height=self.height, width=self.width)
        self._sync_visuals()
        self._renderer.update_scene(self.data, camera=self.camera)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

    def __getstate__(self) -> dict:
        """Pickle support (vector envs, recorders): live MuJoCo views are rebuilt on load."""
        state = self.__dict__.copy()
        state.pop("_warn_structs", None)
        state["_renderer"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._warn_structs = [self.data.warning[w] for _, w in self._warn_idx]

    # ------------------------------------------------------------------ helpers

    @property
    def dt(self) -> float:
        """The control period in seconds (``control_dt``), as the indoor envs' ``dt``: what
        ``CommandLatency(delay_s=...)`` and the recorder's episode duration read."""
        return self.control_dt

    # the intent contract (sa_gym.wrappers.IntentObservation): the hidden intent of info as
    # observation entries, for agents that play the human
    @staticmethod
    def intent_spaces(target_range: float) -> dict[str, spaces.Box]:
        """``intent_phase`` (one-hot over the six :data:`PHASES`) and ``intent_target`` (the key
        pose ``(h, r, theta, bucket angle)`` the phase heads for, clipped to
        ``[-target_range, target_range]``)."""
        return {"intent_phase": spaces.Box(0.0, 1.0, (len(PHASES),), np.float32),
                "intent_target": spaces.Box(-target_range, target_range, (4,), np.float32)}

    @staticmethod
    def encode_intent(info: Mapping[str, Any], target_range: float) -> dict[str, np.ndarray]:
        """The :meth:`intent_spaces` entries of ``info["phase_index"]`` and ``info["target_pose"]``."""
        onehot = np.zeros(len(PHASES), np.float32)
        onehot[int(info["phase_index"])] = 1.0
        return {"intent_phase": onehot,
                "intent_target": np.clip(np.asarray(info["target_pose"], float), -target_range,
                                         target_range).astype(np.float32)}

    @property
    def phase(self) -> str:
        """Ground-truth phase name."""
        return PHASES[self._phase]

    def _check_action(self, action) -> list[float]:
        """The levers (swing, boom, stick, bucket) as 4 finite floats clipped to [-1, 1]."""
        u = check_action(action, self.action_space, "ExcavatorTruckLoadingEnv").tolist()
        return [1.0 if x > 1.0 else (-1.0 if x < -1.0 else x) for x in u]

    def _physics_warning(self) -> str:
        """Name the MuJoCo bad-state warning raised since the last check (error path only)."""
        d = self.data
        found = "the simulation time went backwards (MuJoCo reset the state)"
        for k, (name, w) in enumerate(self._warn_idx):
            n = int(d.warning[w].number)
            if n != self._warn_count[k]:
                self._warn_count[k] = n
                found = f"MuJoCo warning: {name} (MuJoCo reset the state)"
        return found

    def _physics_failure(self, err: str, u):
        self._physics_error = err
        terms = {"dig": 0.0, "load": 0.0, "spill": 0.0, "collision": 0.0,
                 "control": -self._w[4] * sum(x * x for x in u), "success": 0.0}
        obs = {k: v.copy() for k, v in self._last_obs.items()}
        q = obs["joint_pos"].astype(np.float64).tolist()
        info = self._info(q, terms, tuple(self._contact), False)
        info["physics_error"] = err
        info["u_exec"] = np.array(u, dtype=np.float64)
        return obs, float(sum(terms.values())), False, True, info

    def _update_key_poses(self) -> None:
        h = self.soil.pile_height if self.soil is not None else self.layout.pile_height
        task = key_poses_task(self.geometry, self.layout, h, self.phase_params)
        joint = key_poses_joint(self.geometry, task)
        self._key_task, self._key_q = task, joint
        self._key_q_list = joint.tolist()

    def _arm_contacts(self) -> tuple[bool, bool]:
        """Whether the arm touches the ground, and the truck, in the current contacts."""
        ground = truck = False
        gk = self._gk
        for g1, g2 in self.data.contact.geom.tolist():
            k1, k2 = gk[g1], gk[g2]
            if k1 == 3 or k2 == 3:
                other = k2 if k1 == 3 else k1
                if other == 1:
                    ground = True
                elif other == 2:
                    truck = True
        return ground, truck

    def _arm_points(self, q):
        """Bucket pin, edge and centre (world) and the bucket angle from the joint angles."""
        g = self.geometry
        th, a1 = q[0], q[1]
        a2 = a1 + q[2]
        beta = a2 + q[3]
        cb, sb = math.cos(beta), math.sin(beta)
        r_pin = g.boom_foot_x + g.boom_length * math.cos(a1) + g.stick_length * math.cos(a2)
        h_pin = g.boom_foot_z + g.boom_length * math.sin(a1) + g.stick_length * math.sin(a2)
        ct, st = math.cos(th), math.sin(th)
        L, dd = g.bucket_length, g.bucket_depth
        r_tip, h_tip = r_pin + L * cb, h_pin + L * sb
        r_c = r_pin + 0.5 * L * cb - 0.5 * dd * sb
        h_c = h_pin + 0.5 * L * sb + 0.5 * dd * cb
        return ((r_pin * ct, r_pin * st, h_pin), (r_tip * ct, r_tip * st, h_tip),
                (r_c * ct, r_c * st, h_c), beta)

    def _observe(self, q, qd) -> dict[str, np.ndarray]:
        """One float32 buffer in sorted-key order, clipped into the boxes, split into views."""
        g = self.geometry
        (s1, p1, c1), (s2, p2, c2), (s3, p3, c3) = self._cyl
        a1 = q[1]
        a2 = a1 + q[2]
        beta = a2 + q[3]
        soil = self.soil
        buf = np.array((
            q[0],
            math.sqrt(max(s1 - p1 * math.cos(c1 - q[1]), 0.0)),
            math.sqrt(max(s2 - p2 * math.cos(c2 - q[2]), 0.0)),
            math.sqrt(max(s3 - p3 * math.cos(c3 - q[3]), 0.0)),
            beta,
            soil.fill,
            g.boom_foot_z + g.boom_length * math.sin(a1) + g.stick_length * math.sin(a2),
            g.boom_foot_x + g.boom_length * math.cos(a1) + g.stick_length * math.cos(a2),
            q[0], q[0], q[1], q[2], q[3], qd[0], qd[1], qd[2], qd[3],
            soil.truck_load,
        ), dtype=np.float32)
        np.minimum(np.maximum(buf, self._obs_lo, out=buf), self._obs_hi, out=buf)
        return {
            "actuator_pos": buf[0:4],
            "bucket_angle": buf[4:5],
            "bucket_fill": buf[5:6],
            "end_effector": buf[6:9],
            "joint_pos": buf[9:13],
            "joint_vel": buf[13:17],
            "truck_load": buf[17:18],
        }

    def _info(self, q, terms, contact, spill_event) -> dict[str, Any]:
        p = self._phase
        s = self.soil
        return {
            "phase": PHASES[p],
            "phase_index": p,
            "cycle": self._cycle,
            "target_pose": self._key_task[p].copy(),
            "target_joint_pos": self._key_q[p].copy(),
            "key_poses": self._key_q.copy(),
            "key_poses_task": self._key_task.copy(),
            "key_pose_names": KEY_POSE_NAMES,
            "collision": bool(contact[0] or contact[1]),
            "contacts": {"ground": bool(contact[0]), "truck": bool(contact[1])},
            "spill": spill_event,
            "spilled": s.spilled,
            "truck_load": s.truck_load,
            "load_target": self.load_target,
            "counters": self._counters.as_dict(),
            "reward_terms": terms,
            "success": self._success,
            "time": self._counters.time,
        }

    def _sync_visuals(self) -> None:
        m, s = self.model, self.soil
        if s is None:
            return
        m.geom_pos[self._pile_geom, :2] = (s.pile_x, s.pile_y)
        m.geom_size[self._pile_geom, 2] = max(s.pile_height, 1e-4)
        L, hw, dd = self.geometry.bucket_length, self.geometry.bucket_width / 2, self.geometry.bucket_depth
        f = min(max(s.fill, 0.0), 1.0)
        m.geom_size[self._bucket_soil_geom] = [0.45 * L, 0.9 * hw, max(0.5 * dd * f, 1e-4)]
        m.geom_pos[self._bucket_soil_geom] = [0.5 * L, 0.0, dd - 0.5 * dd * f]
        lay = self.layout
        depth = min(s.truck_load * self.soil_params.bucket_capacity
                    / (4 * lay.bed_half_length * lay.bed_half_width), lay.bed_top - lay.bed_floor)
        m.geom_size[self._truck_soil_geom, 2] = max(depth / 2, 1e-4)
        m.geom_pos[self._truck_soil_geom, 2] = lay.bed_floor + max(depth / 2, 1e-4)
