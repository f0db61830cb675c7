"""`ExcavatorTruckLoadingVectorEnv`: ``num_envs`` excavators as one native gymnasium vector env.

``gym.make_vec("sa_gym/ExcavatorTruckLoading-v0", num_envs=16,
vectorization_mode="vector_entry_point")``. Env ``i`` gives exactly what
:class:`ExcavatorTruckLoadingEnv` gives with the same seed (``reset(seed=s)`` seeds env ``i``
with ``s + i``):

* the physics of all envs in one call of MuJoCo's :class:`mujoco.batch.Batch` (its own
  pool of ``num_threads`` threads, in C: bit-identical to ``mj_step`` on each env's data), each
  env on its own model; then, for the whole batch, the physics check; per env only where the
  arm touches something, its contacts with ground and truck;
* for the whole batch in NumPy: the arm's points, the soil step
  (:func:`~sa_gym.envs.excavator.soil.soil_step`: digging, pouring into the truck, back onto
  the pile or onto the ground, spill events), the phase machine
  (:func:`~sa_gym.envs.excavator.phases.next_phase`), the performance counters
  (:class:`~sa_gym.envs.excavator.counters.PerformanceCounters`), the reward terms, the
  observations and the info, built once per batch in gymnasium's vector form;
* per env in Python only what is rare: a completed cycle (new key poses, the per-cycle
  figures), a physics failure (the single env's own report) and the reset.

Each batched operation is the single env's elementwise arithmetic broadcast over the env axis,
in the same order; the trigonometry comes from ``math`` per env as in the single env, and each
env's reward is the single env's ``sum`` of its terms. (``np.minimum``/``np.maximum`` stand for
Python's ``min``/``max``; they differ only in which zero a tie of ``0.0`` and ``-0.0`` gives,
and no value clamped here can be ``-0.0``.) So the results are equal bit for bit, not only
close. The settings (reward weights, soil, phase and counter constants, the time step) are one
for the whole batch.

Between steps the batch holds the physics (in the ``Batch``, one ``mjData`` per env), soil,
phase, counter and contact state of every env. Reading :attr:`envs` (as ``call``,
``get_attr``, ``render`` and SB3's ``env_method`` do) first writes that state back into the
single envs (their ``data`` whole, derived fields included), and the next step reads it from
them again, so what one finds in (or changes on) ``envs[i]`` is always the env's current state.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sa_gym.envs._vector import BatchedVectorEnv, merge_infos, stack_column, sum_terms
from sa_gym.envs.excavator.env import ExcavatorTruckLoadingEnv
from sa_gym.envs.excavator.phases import (
    DUMP,
    KEY_POSE_NAMES,
    PHASES,
    SWING_BACK,
    PhaseParams,
    next_phase,
)

_PHASE_NAMES = np.array(PHASES, dtype=object)
_TWO_PI = 2.0 * math.pi


def phase_table(params: PhaseParams) -> np.ndarray:
    """:func:`~sa_gym.envs.excavator.phases.next_phase` tabulated over what it reads.

    ``next_phase`` depends on its inputs only through ``in_soil``, ``reached``,
    ``pouring_to_truck``, whether the bucket is empty, loaded or neither (``fill <
    empty_fill``, ``fill >= loaded_fill``: exclusive) and whether the swing offset is near the
    pile, toward the truck or neither (``|offset| < swing_tolerance``, ``offset >=
    swing_tolerance``: exclusive). Entry ``72 phase + 24 f + 8 o + 4 in_soil + 2 reached +
    pouring`` (``f``: 0 empty, 1 neither, 2 loaded; ``o``: 0 near, 1 toward the truck, 2
    neither) is the next phase, computed by ``next_phase`` itself on a representative input.
    """
    fills = (0.0, 0.5 * (params.empty_fill + params.loaded_fill), params.loaded_fill)
    offsets = (0.0, params.swing_tolerance, -params.swing_tolerance)
    table = np.zeros(6 * 72, np.int64)
    for phase in range(6):
        for f, fill in enumerate(fills):
            for o, offset in enumerate(offsets):
                for code in range(8):
                    table[72 * phase + 24 * f + 8 * o + code] = next_phase(
                        phase, in_soil=bool(code & 4), fill=fill, swing_offset=offset,
                        pouring_to_truck=bool(code & 1), reached=bool(code & 2), params=params)
    return table


def next_phases(table: np.ndarray, phase: np.ndarray, in_soil: np.ndarray, fill: np.ndarray, offset: np.ndarray,
                pouring_to_truck: np.ndarray, reached: np.ndarray, thresholds: tuple[float, ...]) -> np.ndarray:
    """:func:`~sa_gym.envs.excavator.phases.next_phase` of every env at once, from
    :func:`phase_table`; ``thresholds``: ``(loaded_fill, empty_fill, swing_tolerance, ...)``."""
    loaded_fill, empty_fill, swing_tol = thresholds[:3]
    return table[72 * phase + 40 + 24 * (fill >= loaded_fill) - 24 * (fill < empty_fill)
                 - 16 * (np.abs(offset) < swing_tol) - 8 * (offset >= swing_tol)
                 + 4 * in_soil + 2 * reached + pouring_to_truck]


class ExcavatorTruckLoadingVectorEnv(BatchedVectorEnv):
    """``num_envs`` :class:`~sa_gym.envs.excavator.env.ExcavatorTruckLoadingEnv` in one batch.

    Observations are the single env's ``Dict`` with a leading env axis; actions ``(num_envs, 4)``
    in ``[-1, 1]``; gymnasium's next-step autoreset; ``info`` in the vector form.

    Args:
        num_envs: the number of excavators.
        max_episode_steps: the ``TimeLimit`` (``gym.make_vec`` passes the registration's 3000).
        num_threads: threads of the ``mujoco.batch.Batch`` stepping the physics (``None``: one
            per core); results do not depend on it.
        **env_kwargs: :class:`~sa_gym.envs.excavator.env.ExcavatorTruckLoadingEnv` arguments,
            the same for every env.
    """

    env_class = ExcavatorTruckLoadingEnv

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None,
                 num_threads: int | None = None, **env_kwargs: Any):
        super().__init__(num_envs, max_episode_steps=max_episode_steps, num_threads=num_threads, **env_kwargs)
        n = self.num_envs
        self._configure(self._env_list[0])

        def zeros(*shape, dtype=np.float64):
            return np.zeros((n, *shape), dtype)

        # soil: pile centre, R^2, (2/3) pi R^2, height; bucket fill, truck load, spilled, returned, spill run
        (self._px, self._py, self._r2, self._vk, self._height, self._fill, self._truck, self._spilled,
         self._returned, self._spill_run) = (zeros() for _ in range(10))
        self._spill_events = zeros(dtype=np.int64)
        self._spill_counted = zeros(dtype=np.bool_)
        self._bed = zeros(7)  # x, y, cos(yaw), sin(yaw), half length, half width, floor
        self._tip_prev = zeros(3)
        self._contact = zeros(2, dtype=np.bool_)
        self._phase = zeros(dtype=np.int64)
        self._cycle = zeros(dtype=np.int64)
        self._success = zeros(dtype=np.bool_)
        self._key_q = zeros(6, 4)
        self._key_task = zeros(6, 4)
        self._truck_sign = zeros()
        self._pile_angle = zeros()
        # counters
        self._time = zeros()
        (self._actions, self._wrong, self._collisions, self._spills, self._cycle_actions0,
         self._cycle_err0) = (zeros(dtype=np.int64) for _ in range(6))
        self._completion = zeros()
        self._completed = zeros(dtype=np.bool_)
        self._levers = zeros(4, dtype=np.int64)
        self._cycle_start = zeros()
        #: per env, info["counters"]'s cycle_times, cycle_actions, cycle_erroneous tuples
        self._cycle_columns = [np.full(n, None, dtype=object) for _ in range(3)]
        self._ready = zeros(dtype=np.bool_)  # reset at least once
        # one step's physics, per env
        self._qb, self._joints = zeros(4), zeros(8)  # joint positions before; positions, velocities after
        self._q, self._qd = self._joints[:, :4], self._joints[:, 4:]
        self._touch = zeros(2, dtype=np.bool_)
        self._errors: list[str | None] = [None] * n  # why env i's physics failed (where _failing)
        self._failing = zeros(dtype=np.bool_)
        self._make_batch()
        w = [w for _, w in self._env_list[0]._warn_idx]  # the warnings the single env checks: consecutive
        self._b_warn = self._b_warnings[:, w[0]:w[-1] + 1]  # their counts (a live view)
        assert self._b_warn.shape[1] == len(w) == w[-1] - w[0] + 1
        self._warn_base = zeros(len(w), dtype=self._b_warn.dtype)  # their counts after the last check
        self._span = zeros()  # a step's seconds
        self._unchecked = zeros(dtype=np.bool_)  # read from the env since the last finiteness check
        self._halted = zeros(dtype=np.bool_)  # truncated by a physics failure, not yet reset
        self._names = np.full(n, None, dtype=object)
        for i in range(n):
            self._names[i] = KEY_POSE_NAMES

    # ------------------------------------------------------------------- the single envs
    @staticmethod
    def _settings(env: ExcavatorTruckLoadingEnv) -> tuple[tuple[str, Any], ...]:
        """What the batch reads of an env's settings (one value for the whole batch)."""
        return (("geometry", env.geometry), ("_cyl", env._cyl), ("_obs_lo", env._obs_lo.tobytes()),
                ("_obs_hi", env._obs_hi.tobytes()), ("_w", env._w), ("control_dt", env.control_dt),
                ("load_target", env.load_target), ("terminate_on_success", env.terminate_on_success),
                ("soil_params", env.soil_params), ("phase_params", env.phase_params),
                ("_counters.config", env._counters.config), ("the substeps", env._n_sub))

    def _configure(self, first: ExcavatorTruckLoadingEnv) -> None:
        """The batch's constants from the settings of ``first`` (the same in every env)."""
        self._settings_key = self._settings(first)
        g, sp, pp = first.geometry, first.soil_params, first.phase_params
        self._arm = (g.boom_foot_x, g.boom_foot_z, g.boom_length, g.stick_length, g.bucket_length, g.bucket_depth)
        self._cyl = first._cyl
        self._obs_lo, self._obs_hi = first._obs_lo, first._obs_hi
        self._w = first._w
        self._dt = first.control_dt
        self._n_sub = first._n_sub
        self._load_target = first.load_target
        self._terminate = first.terminate_on_success
        self._soil = (sp.bucket_capacity, sp.fill_efficiency * sp.bucket_width, sp.max_cut_depth,
                      math.cos(sp.max_attack_angle), sp.hold_tilt, sp.empty_tilt, sp.pour_rate * first.control_dt,
                      sp.spill_event_volume)
        self._phase_thresholds = (pp.loaded_fill, pp.empty_fill, pp.swing_tolerance, pp.pose_tolerance)
        self._phase_table = phase_table(pp)
        cc = first._counters.config
        self._levers_on_off = (cc.on_threshold, cc.off_threshold)
        self._joint_tol = np.array(cc.joint_tolerance, dtype=np.float64)

    def _after_reset(self, i: int) -> None:
        self._read(i, reset=True)

    def _read(self, i: int, reset: bool = False) -> None:
        """Env ``i``'s state into the batch (``reset``: the env was just reset)."""
        env = self._env_list[i]
        s = env.soil
        self._ready[i] = s is not None
        if s is None:
            return
        r = s.pile_radius
        self._px[i], self._py[i], self._r2[i], self._vk[i] = s.pile_x, s.pile_y, r * r, (2.0 / 3.0) * math.pi * r * r
        self._height[i], self._fill[i], self._truck[i] = s.pile_height, s.fill, s.truck_load
        self._spilled[i], self._returned[i], self._spill_run[i] = s.spilled, s.returned, s.spill_run
        self._spill_events[i], self._spill_counted[i] = s.spill_events, s.spill_counted
        b = env._bed
        self._bed[i] = (b.x, b.y, math.cos(b.yaw), math.sin(b.yaw), b.half_length, b.half_width, b.floor)
        self._tip_prev[i] = env._tip_prev
        self._contact[i] = env._contact
        self._phase[i], self._cycle[i], self._success[i] = env._phase, env._cycle, env._success
        self._key_q[i], self._key_task[i] = env._key_q, env._key_task
        self._truck_sign[i], self._pile_angle[i] = env._truck_sign, env.layout.pile_angle
        c = env._counters
        self._time[i], self._actions[i], self._wrong[i] = c.time, c.actions, c.wrong_direction
        self._collisions[i], self._spills[i] = c.collisions, c.spills
        self._completed[i] = c.completion_time is not None
        self._completion[i] = c.completion_time if c.completion_time is not None else 0.0
        self._levers[i] = c._lever_state
        self._cycle_start[i], self._cycle_actions0[i], self._cycle_err0[i] = (c._cycle_start, c._cycle_actions0,
                                                                             c._cycle_err0)
        self._cycle_tuples(i, c)
        for k, v in env._last_obs.items():
            self._obs[k][i] = v
        self._load_physics(i, reset)
        self._warn_base[i] = env._warn_count
        self._span[i] = env._n_sub * env.model.opt.timestep
        self._unchecked[i] = True
        self._halted[i] = env._physics_error is not None

    def _cycle_tuples(self, i: int, counters) -> None:
        for column, values in zip(self._cycle_columns, (counters.cycle_times, counters.cycle_actions,
                                                        counters.cycle_erroneous)):
            column[i] = tuple(values)

    def _write_back(self, i: int) -> None:
        """The batch's state of env ``i`` into the env."""
        if not self._ready[i]:
            return
        env = self._env_list[i]
        self._store_physics(i)
        s = env.soil
        s.pile_height, s.fill, s.truck_load = self._height[i].item(), self._fill[i].item(), self._truck[i].item()
        s.spilled, s.returned, s.spill_run = self._spilled[i].item(), self._returned[i].item(), self._spill_run[i].item()
        s.spill_events, s.spill_counted = int(self._spill_events[i]), bool(self._spill_counted[i])
        env._tip_prev = tuple(self._tip_prev[i].tolist())
        env._contact = self._contact[i].tolist()
        env._phase, env._cycle, env._success = int(self._phase[i]), int(self._cycle[i]), bool(self._success[i])
        c = env._counters
        c.time, c.actions, c.wrong_direction = self._time[i].item(), int(self._actions[i]), int(self._wrong[i])
        c.collisions, c.spills = int(self._collisions[i]), int(self._spills[i])
        c.completion_time = self._completion[i].item() if self._completed[i] else None
        c._lever_state = self._levers[i].tolist()
        c._cycle_start, c._cycle_actions0, c._cycle_err0 = (self._cycle_start[i].item(), int(self._cycle_actions0[i]),
                                                           int(self._cycle_err0[i]))
        env._last_obs = {k: v[i].copy() for k, v in self._obs.items()}

    # ------------------------------------------------------------------- one step
    def _physics(self, ids: np.ndarray, u: np.ndarray) -> None:
        """The single env's physics for envs ``ids`` in one ``Batch`` call, then its MuJoCo
        checks, the joint state after it and, where the arm touches something, the arm's
        contacts (the joint state was checked finite before)."""
        b, envs = self._batch, self._env_list
        if not len(ids):
            return
        whole = len(ids) == self.num_envs
        sel = slice(None) if whole else ids
        self._b_ctrl[sel] = u[sel]
        t_expected = self._b_time[sel] + self._span[sel]
        b.step(None if whole else ids, nstep=self._n_sub)
        self._b_newer[sel] = True
        warned = self._b_time[sel] < t_expected - 1e-6
        if np.count_nonzero(self._b_warn != self._warn_base):  # some env's counts rose (rare)
            warned |= (self._b_warn[sel] != self._warn_base[sel]).any(axis=1)
        self._q[sel], self._qd[sel] = self._b_qpos[sel], self._b_qvel[sel]
        if np.count_nonzero(warned):
            for i in ids[warned]:
                self._store_physics(i)
                self._errors[i] = envs[i]._physics_warning()
                self._failing[i] = True
        ncon = self._b_ncon[sel]
        if np.count_nonzero(ncon):
            for i in ids[(ncon > 0) & ~warned]:
                self._store_physics(i)
                self._touch[i] = envs[i]._arm_contacts()

    @staticmethod
    def _nonfinite(joints: np.ndarray) -> np.ndarray | None:
        """Rows ``(q, qd)`` where the single env's ``math.isfinite(sum(q) + sum(qd))`` fails (sums
        left to right), or ``None`` where it holds for every row."""
        if np.abs(joints).max(initial=0.0) < 1e300:
            return None  # all finite, and eight such numbers cannot sum to inf
        j = joints
        bad = ~np.isfinite((((j[:, 0] + j[:, 1]) + j[:, 2]) + j[:, 3]) + (((j[:, 4] + j[:, 5]) + j[:, 6]) + j[:, 7]))
        return bad if bad.any() else None

    def _step_envs(self, ids: np.ndarray, actions: np.ndarray) -> dict[str, Any]:
        envs = self._env_list
        self._take_back()
        sel = slice(None) if len(ids) == self.num_envs else ids
        if not self._ready[sel].all():
            raise RuntimeError(f"env {ids[~self._ready[sel]][0]}: call reset() before step()")
        if np.count_nonzero(self._halted[sel]):
            i = ids[self._halted[sel]][0]
            raise RuntimeError(f"env {i}: step() after a physics error ({envs[i]._physics_error}); "
                               "call reset() first")
        # the single env's clipping: min(max(u, -1), 1) on the same floats
        u = np.minimum(np.maximum(actions, -1.0), 1.0)
        errors, failing = self._errors, self._failing
        failing[sel] = False
        self._qb[sel] = self._b_qpos[sel]
        # the state before the step: checked after the last step, or read from the env since
        if np.count_nonzero(self._unchecked[sel]):
            k = ids[self._unchecked[sel]]
            self._unchecked[k] = False
            bad = self._nonfinite(np.concatenate((self._b_qpos[k], self._b_qvel[k]), axis=1))
            if bad is not None:
                failing[k[bad]] = True
                for i in k[bad]:
                    errors[i] = "non-finite joint state before the step"
        self._touch[sel] = False
        going = ids[~failing[sel]] if np.count_nonzero(failing[sel]) else ids
        self._dirty = True  # from here on the batch holds newer state (also if MuJoCo raises)
        self._physics(going, u)
        after = ids[~failing[sel]] if np.count_nonzero(failing[sel]) else ids
        bad = self._nonfinite(self._joints if len(after) == self.num_envs else self._joints[after])
        if bad is not None:
            failing[after[bad]] = True
            for i in after[bad]:
                errors[i] = "non-finite joint state"
        failed = ids[failing[sel]].tolist() if np.count_nonzero(failing[sel]) else []
        ok = ids[~failing[sel]] if failed else ids
        infos: dict[str, Any] = {}
        if len(ok):
            infos = self._conclude(ok, u)
        if failed:
            merge_infos(infos, self._fail(failed, u))
            self._retype_merged(infos)
        return infos

    def _retype_merged(self, infos: dict[str, Any]) -> None:
        # counters.completion_time is None before success and a float after it: rebuilt from
        # every env's value, typed by the lowest env as gymnasium types it
        counters = infos.get("counters")
        if counters is None or "completion_time" not in counters:
            return
        ids = np.flatnonzero(counters["_completion_time"])
        values = [self._completion[i].item() if self._completed[i] else None for i in ids]
        counters["completion_time"] = stack_column(values, ids, self.num_envs)

    def _fail(self, ids: list[int], u: np.ndarray) -> dict[str, Any]:
        """Envs whose physics failed: the single env's own report from its last valid step."""
        def report(i: int):
            self._write_back(i)
            self._halted[i] = True
            return self._env_list[i]._physics_failure(self._errors[i], u[i].tolist())

        return self._reports(ids, report)

    def _conclude(self, ids: np.ndarray, u_all: np.ndarray) -> dict[str, Any]:
        """Soil, phases, counters, rewards, observations and info of the envs ``ids`` whose
        physics went well (:meth:`ExcavatorTruckLoadingEnv._step_clipped` after ``mj_step``)."""
        n, m = self.num_envs, len(ids)
        sel = slice(None) if m == n else ids
        q, qd, qb, u = self._q[sel], self._qd[sel], self._qb[sel], u_all[sel]

        # -- the arm's points (_arm_points) and the cylinder angles (_observe) -----------------
        th, a1 = q[:, 0], q[:, 1]
        a2 = a1 + q[:, 2]
        beta = a2 + q[:, 3]
        (s1, p1, c1), (s2, p2, c2), (s3, p3, c3) = self._cyl
        angles = np.concatenate((a1, a2, beta, th, c1 - q[:, 1], c2 - q[:, 2], c3 - q[:, 3])).tolist()
        ca1, ca2, cb, ct, cy1, cy2, cy3 = np.array(list(map(math.cos, angles))).reshape(7, m)
        sa1, sa2, sb, st = np.array(list(map(math.sin, angles[:4 * m]))).reshape(4, m)
        bfx, bfz, bl, sl, L, dd = self._arm
        r_pin = bfx + bl * ca1 + sl * ca2
        h_pin = bfz + bl * sa1 + sl * sa2
        r_tip, h_tip = r_pin + L * cb, h_pin + L * sb
        r_c = r_pin + 0.5 * L * cb - 0.5 * dd * sb
        h_c = h_pin + 0.5 * L * sb + 0.5 * dd * cb
        tx, ty = r_tip * ct, r_tip * st
        cx, cy = r_c * ct, r_c * st

        # -- soil (soil_step) ------------------------------------------------------------------
        cap, fe_bw, max_cut, cos_attack, hold_tilt, empty_tilt, pour_max, event_volume = self._soil
        px, py, r2, vk = self._px[sel], self._py[sel], self._r2[sel], self._vk[sel]
        height, fill = self._height[sel].copy(), self._fill[sel].copy()
        ex, ey = tx - px, ty - py
        rho2 = (ex * ex + ey * ey) / r2
        inside = rho2 < 1.0
        surface = np.zeros(m)
        surface[inside] = height[inside] * np.sqrt(1.0 - rho2[inside])
        pen = surface - h_tip
        in_soil = pen > 0.0
        n0, n1, n2 = sb * ct, sb * st, -cb
        dug, to_truck, spilled, returned = np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m)
        digging = in_soil & (fill < 1.0)
        if digging.any():
            tp = self._tip_prev[sel]
            dx, dy, dz = tx - tp[:, 0], ty - tp[:, 1], h_tip - tp[:, 2]
            adv = dx * n0 + dy * n1 + dz * n2
            dist = np.sqrt(dx * dx + dy * dy + dz * dz)
            cut = digging & (adv > 0.0) & (adv >= dist * cos_attack)
            if cut.any():
                vol = np.minimum(np.minimum(fe_bw * np.minimum(pen, max_cut) * adv, (1.0 - fill) * cap), vk * height)
                take = cut & (vol > 0.0)
                k = np.flatnonzero(take)
                height[k] = np.maximum(vk[k] * height[k] - vol[k], 0.0) / vk[k]
                dug[k] = vol[k] / cap
                fill[k] = np.minimum(1.0, fill[k] + dug[k])
        pouring = np.flatnonzero(~in_soil & (fill > 0.0))
        if len(pouring):
            tilt = np.array(list(map(math.acos, np.minimum(1.0, np.maximum(-1.0, n2[pouring])).tolist())))
            holds = np.where(tilt <= hold_tilt, 1.0,
                             np.where(tilt >= empty_tilt, 0.0, (empty_tilt - tilt) / (empty_tilt - hold_tilt)))
            excess = fill[pouring] - holds
            k = pouring[excess > 0.0]
            if len(k):
                out = np.minimum(excess[excess > 0.0], pour_max)
                fill[k] = np.maximum(0.0, fill[k] - out)
                bx, by, bc, bs, hl, hw, floor = self._bed[sel][k].T
                bdx, bdy = cx[k] - bx, cy[k] - by
                in_bed = ((np.abs(bc * bdx + bs * bdy) < hl) & (np.abs(-bs * bdx + bc * bdy) < hw)
                          & (h_c[k] > floor))
                pdx, pdy = cx[k] - px[k], cy[k] - py[k]
                on_pile = ~in_bed & (pdx * pdx + pdy * pdy < r2[k])
                ground = ~in_bed & ~on_pile
                to_truck[k[in_bed]] = out[in_bed]
                returned[k[on_pile]] = out[on_pile]
                spilled[k[ground]] = out[ground]
                kp = k[on_pile]
                height[kp] = np.maximum(vk[kp] * height[kp] + out[on_pile] * cap, 0.0) / vk[kp]
        truck = self._truck[sel] + to_truck
        self._truck[sel] = truck
        self._returned[sel] += returned
        self._spilled[sel] += spilled
        spilling = spilled > 0.0
        spill_run = np.where(spilling, self._spill_run[sel] + spilled, 0.0)
        spill_event = spilling & ~self._spill_counted[sel] & (spill_run > event_volume)
        self._spill_run[sel] = spill_run
        self._spill_counted[sel] = spilling & (self._spill_counted[sel] | spill_event)
        self._spill_events[sel] += spill_event
        self._height[sel], self._fill[sel] = height, fill
        tip_prev = self._tip_prev
        tip_prev[sel, 0], tip_prev[sel, 1], tip_prev[sel, 2] = tx, ty, h_tip

        # -- contacts: onsets per kind ---------------------------------------------------------
        touch, before = self._touch[sel], self._contact[sel]
        new_coll = (touch & ~before).sum(axis=1)
        self._contact[sel] = touch
        touching = touch[:, 0] | touch[:, 1]

        # -- phases (next_phase; the target before the update is the one steered to) ----------
        pose_tol = self._phase_thresholds[3]
        rows = np.arange(m)
        key_q = self._key_q[sel]
        phase_before = self._phase[sel].copy()  # sel may be a slice: a view
        target, nxt = key_q[rows, phase_before], key_q[rows, (phase_before + 1) % 6]
        offset = self._truck_sign[sel] * ((th - self._pile_angle[sel] + math.pi) % _TWO_PI - math.pi)
        near = np.abs(q - target) <= pose_tol
        reached = near[:, 0] & near[:, 1] & near[:, 2] & near[:, 3]
        phase = next_phases(self._phase_table, phase_before, in_soil, fill, offset, to_truck > 0.0, reached,
                            self._phase_thresholds)
        self._phase[sel] = phase
        cycle_done = (phase_before == DUMP) & (phase == SWING_BACK)
        newly = cycle_done & ~self._success[sel] & (truck >= self._load_target)
        success = self._success[sel] | newly
        self._success[sel] = success
        self._cycle[sel] += cycle_done

        # -- counters (PerformanceCounters.update) ---------------------------------------------
        on, off = self._levers_on_off
        time = self._time[sel] + self._dt
        self._time[sel] = time
        au = np.abs(u)
        pressed = au >= on
        direction = np.where(u > 0, 1, -1)
        levers = self._levers[sel]
        onset = np.where(pressed & (direction != levers), direction, 0)
        self._levers[sel] = np.where(pressed, direction, np.where(au < off, 0, levers))
        tol = self._joint_tol
        needed = (onset * (target - qb) > tol) | (onset * (nxt - qb) > tol)
        started = onset != 0
        actions = self._actions[sel] + started.sum(axis=1)
        wrong = self._wrong[sel] + (started & ~needed).sum(axis=1)
        collisions = self._collisions[sel] + new_coll
        spills = self._spills[sel] + spill_event
        self._actions[sel], self._wrong[sel], self._collisions[sel], self._spills[sel] = actions, wrong, collisions, spills
        erroneous = wrong + collisions + spills
        if cycle_done.any():  # rare: a cycle completed
            for j in np.flatnonzero(cycle_done):
                self._complete_cycle(int(ids[j]), height[j].item())
            completes = newly & ~self._completed[sel]
            if completes.any():
                k = ids[completes]
                self._completion[k] = time[completes]
                self._completed[k] = True

        # -- rewards ---------------------------------------------------------------------------
        w_dig, w_load, w_spill, w_coll, w_ctrl, bonus = self._w
        terms = {
            "dig": w_dig * (dug - returned),
            "load": w_load * to_truck,
            "spill": -w_spill * spilled,
            "collision": np.where(touching, -w_coll, 0.0),
            "control": -w_ctrl * (u[:, 0] * u[:, 0] + u[:, 1] * u[:, 1] + u[:, 2] * u[:, 2] + u[:, 3] * u[:, 3]),
            "success": np.where(newly, bonus, 0.0),
        }
        self._rewards[sel] = sum_terms(terms.values())
        self._terminations[sel] = success & self._terminate
        self._truncations[sel] = False

        # -- observations (_observe: one float32 buffer, clipped) ------------------------------
        buf = np.empty((m, 18))
        buf[:, 0] = th
        buf[:, 1] = np.sqrt(np.maximum(s1 - p1 * cy1, 0.0))
        buf[:, 2] = np.sqrt(np.maximum(s2 - p2 * cy2, 0.0))
        buf[:, 3] = np.sqrt(np.maximum(s3 - p3 * cy3, 0.0))
        buf[:, 4] = beta
        buf[:, 5] = fill
        buf[:, 6] = h_pin
        buf[:, 7] = r_pin
        buf[:, 8] = th
        buf[:, 9:13] = q
        buf[:, 13:17] = qd
        buf[:, 17] = truck
        obs32 = np.minimum(np.maximum(buf.astype(np.float32), self._obs_lo), self._obs_hi)
        obs = self._obs
        obs["actuator_pos"][sel] = obs32[:, 0:4]
        obs["bucket_angle"][sel] = obs32[:, 4:5]
        obs["bucket_fill"][sel] = obs32[:, 5:6]
        obs["end_effector"][sel] = obs32[:, 6:9]
        obs["joint_pos"][sel] = obs32[:, 9:13]
        obs["joint_vel"][sel] = obs32[:, 13:17]
        obs["truck_load"][sel] = obs32[:, 17:18]

        # -- info, in the vector form (_info) --------------------------------------------------
        every = m == n
        if every:  # a mask per key (40 keys): separate arrays, one allocation
            masks = np.ones((40, n), np.bool_)
        else:
            masks = np.zeros((40, n), np.bool_)
            masks[:, ids] = True
        spare = iter(masks)

        def full(values, dtype, shape=()):
            if every:
                return np.array(values, dtype=dtype)
            out = np.zeros((n, *shape), dtype)
            out[sel] = values
            return out

        def objects(column: np.ndarray) -> np.ndarray:  # rows of a cached object column
            if every:
                return column.copy()
            out = np.full(n, None, dtype=object)
            out[sel] = column[sel]
            return out

        def vector(d: dict) -> dict:
            out = {}
            for key, value in d.items():
                mask = next(spare, None)
                out[key], out[f"_{key}"] = value, masks[0].copy() if mask is None else mask
            return out

        key_q, key_task = self._key_q[sel], self._key_task[sel]
        if every:
            phase_names = _PHASE_NAMES[phase]  # a new object array
        else:
            phase_names = np.full(n, None, dtype=object)
            phase_names[sel] = _PHASE_NAMES[phase]
        completed = self._completed[sel]
        if completed.any():  # typed by the first env's value, as gymnasium does
            completion = stack_column([t if done else None for t, done in zip(self._completion[sel].tolist(),
                                                                              completed.tolist())], ids, n)
        else:
            completion = np.full(n, None, dtype=object)
        cycle_columns = [objects(column) for column in self._cycle_columns]
        counters = vector({
            "time": full(time, np.float64),
            "completion_time": completion,
            "actions": full(actions, np.int64),
            "erroneous_actions": full(erroneous, np.int64),
            "wrong_direction": full(wrong, np.int64),
            "collisions": full(collisions, np.int64),
            "spills": full(spills, np.int64),
            "cycle_times": cycle_columns[0],
            "cycle_actions": cycle_columns[1],
            "cycle_erroneous": cycle_columns[2],
            "current_cycle_time": full(time - self._cycle_start[sel], np.float64),
            "current_cycle_actions": full(actions - self._cycle_actions0[sel], np.int64),
            "current_cycle_erroneous": full(erroneous - self._cycle_err0[sel], np.int64),
        })
        info = vector({
            "phase": phase_names,
            "phase_index": full(phase, np.int64),
            "cycle": full(self._cycle[sel], np.int64),
            "target_pose": full(key_task[rows, phase], np.float64, (4,)),
            "target_joint_pos": full(key_q[rows, phase], np.float64, (4,)),
            "key_poses": full(key_q, np.float64, (6, 4)),
            "key_poses_task": full(key_task, np.float64, (6, 4)),
            "key_pose_names": objects(self._names),
            "collision": full(touching, np.bool_),
            "contacts": vector({"ground": full(touch[:, 0], np.bool_), "truck": full(touch[:, 1], np.bool_)}),
            "spill": full(spill_event, np.bool_),
            "spilled": full(self._spilled[sel], np.float64),
            "truck_load": full(truck, np.float64),
            "load_target": np.where(masks[0], self._load_target, 0.0),
            "counters": counters,
            "reward_terms": vector({k: full(v, np.float64) for k, v in terms.items()}),
            "success": full(success, np.bool_),
            "time": full(time, np.float64),
            "u_exec": full(u, np.float64, (4,)),
        })
        return info

    def _complete_cycle(self, i: int, pile_height: float) -> None:
        """Env ``i`` completed a cycle: its new key poses (from the pile as it is now) and the
        cycle's figures, as the single env and its counters do."""
        env = self._env_list[i]
        env.soil.pile_height = pile_height
        env._update_key_poses()
        self._key_q[i], self._key_task[i] = env._key_q, env._key_task
        c, t = env._counters, self._time[i].item()
        erroneous = int(self._wrong[i] + self._collisions[i] + self._spills[i])
        c.cycle_times.append(t - self._cycle_start[i].item())
        c.cycle_actions.append(int(self._actions[i] - self._cycle_actions0[i]))
        c.cycle_erroneous.append(erroneous - int(self._cycle_err0[i]))
        self._cycle_start[i], self._cycle_actions0[i], self._cycle_err0[i] = t, self._actions[i], erroneous
        self._cycle_tuples(i, c)


__all__ = ["ExcavatorTruckLoadingVectorEnv", "next_phases", "phase_table"]
