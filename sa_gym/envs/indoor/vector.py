"""`IndoorTeleopVectorEnv`: ``num_envs`` indoor robots as one native gymnasium vector env.

``gym.make_vec("sa_gym/IndoorTeleop-v0", num_envs=16, vectorization_mode="vector_entry_point")``
(every indoor id registers it). Env ``i`` gives exactly what :class:`IndoorTeleopEnv` gives
with the same seed (``reset(seed=s)`` seeds env ``i`` with ``s + i``), through the same code:

* the physics substeps of all envs, one call of MuJoCo's :class:`mujoco.batch.Batch` each
  (its own ``num_threads`` threads, in C: bit-identical to ``mj_step`` on each env's data),
  with the joystick command rotated by every env's yaw before each substep; the contacts of an
  env read only while it touches something, the physics check on whole arrays first;
* the laser of all envs in one call of a second batch on the same models (``mj_ray`` per beam,
  on the same threads: within the laser's range the ranges of the single env's
  ``mj_multiRay``, and beyond it both read as no return);
* per env in Python: the laser noise, drawn from the env's own generator into one array;
* for the whole batch in NumPy: the beam directions, clipping, velocity and pose observations,
  the reward terms and the info arrays (built once per batch in gymnasium's vector form,
  ``_key`` masks included); ``info["candidates"]`` is a :class:`~sa_gym.envs._lazy.LazyDict`
  whose points and distances (every candidate's target point,
  :meth:`SemanticMap.target_points_map_batch`, in each robot's frame) are computed for the
  whole batch when it is first read, from that step's poses, as the single env's are;
* per env in Python: the task update (:func:`~sa_gym.envs.indoor.tasks.update_task`, a pure
  function of a few scalars), the target's point (:meth:`SemanticMap.target_point_xy`, as the
  single env computes it), and the reset (rare: it samples a start pose).

Each batched operation is the single env's elementwise arithmetic broadcast over the env axis
(heading cosines come from ``math.cos`` per env, as in the single env), so the results are
equal bit for bit, not only close.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from sa_gym.envs._lazy import LazyDict
from sa_gym.envs._vector import BatchedVectorEnv, merge_infos, sum_terms
from sa_gym.envs.indoor.env import IndoorTeleopEnv
from sa_gym.envs.indoor.tasks import update_task


class IndoorTeleopVectorEnv(BatchedVectorEnv):
    """``num_envs`` :class:`~sa_gym.envs.indoor.env.IndoorTeleopEnv` in one batch.

    Observations are the single env's ``Dict`` with a leading env axis; actions ``(num_envs, 3)``
    in ``[-1, 1]``; gymnasium's next-step autoreset; ``info`` in the vector form (``intent``,
    ``candidates``, ``reward_terms`` as nested dicts of arrays; ``u_exec`` masked off on the
    reset step).

    Args:
        num_envs: the number of robots.
        max_episode_steps: the ``TimeLimit`` (``gym.make_vec`` passes the registration's 600).
        num_threads: threads stepping the physics and the laser (``None``: one per core).
        **env_kwargs: :class:`~sa_gym.envs.indoor.env.IndoorTeleopEnv` arguments, the same
            for every env (``scenario``, ``task``, ``laser_beams``, ...).
    """

    env_class = IndoorTeleopEnv

    def __init__(self, num_envs: int = 1, *, max_episode_steps: int | None = None,
                 num_threads: int | None = None, **env_kwargs: Any):
        super().__init__(num_envs, max_episode_steps=max_episode_steps, num_threads=num_threads, **env_kwargs)
        first = self._env_list[0]
        n, beams = self.num_envs, len(first.beam_angles)
        # every env's laser buffer is a row of one array: the batch reads it without a copy
        self._ranges = np.zeros((n, beams))
        self._vecs = np.zeros((n, 3 * beams))  # beam directions, (x, y, z) per beam, z = 0
        self._beams = beams
        self._poses = np.zeros((n, 3))
        self._cos = np.zeros(n)
        self._sin = np.zeros(n)
        self._qvel = np.zeros((n, 3))
        self._collided = np.zeros(n, np.bool_)
        self._errors: list[str] = [""] * n
        self._phi = np.zeros(n)
        self._last_pose = np.zeros((n, 3))
        smap = first.semantic_map
        self._smap = smap
        self._index = smap.index
        self._cand_ids, self._cand_types = first._cand_ids, first._cand_types
        self._cand_names = np.empty((2, n), dtype=object)  # info["candidates"]["ids"] and ["types"] per env
        for i in range(n):
            self._cand_names[0, i], self._cand_names[1, i] = self._cand_ids, self._cand_types
        self._configure(first)
        # the physics, and a second batch on the same models for the laser: its rays would leave
        # the physics batch's data with kinematics the single env's data does not have
        self._make_batch()
        self._ray_batch = mujoco.batch.Batch(first.model, n, nthread=self.num_threads, persistent=True)
        self._ray_batch.set_models([env.model for env in self._env_list])
        self._ray_pnt = np.zeros((n, 1, 3))  # the laser origins, broadcast along the beams
        self._noise = np.zeros((n, beams))
        self._geomgroup, self._robot_body = first._geomgroup, first._robot_body
        self._vmax, self._wmax = np.zeros(n), np.zeros(n)  # each env's speeds (read per env)
        (self._qx, self._qy, self._qyaw), self._vadr = first._qadr.tolist(), first._vadr
        self._warn_base = np.zeros(n, np.int64)  # each env's warning total at its last check
        self._last_cmd = np.zeros((n, 3))
        self._ready = np.zeros(n, np.bool_)

    @staticmethod
    def _settings(env: IndoorTeleopEnv) -> tuple[tuple[str, Any], ...]:
        """What the batch reads of an env's settings once for all envs (the speeds it reads per
        env)."""
        return (("n_substeps", env.n_substeps), ("beam_angles", env.beam_angles.tobytes()),
                ("laser_noise_std", env.laser_noise_std), ("laser_range", env.laser_range),
                ("_vel_bound", env._vel_bound.tobytes()), ("_pose_low", env._pose_low.tobytes()),
                ("_pose_high", env._pose_high.tobytes()), ("progress_scale", env.progress_scale),
                ("collision_penalty", env.collision_penalty), ("time_penalty", env.time_penalty),
                ("success_bonus", env.success_bonus))

    def _configure(self, first: IndoorTeleopEnv) -> None:
        super()._configure(first)
        if len(first.beam_angles) != self._beams:
            raise ValueError(f"envs[0] has {len(first.beam_angles)} laser beams, built with {self._beams}: the "
                             "beams are fixed at construction; build the vector env with laser_beams")
        self._n_sub = first.n_substeps
        self._beam_cos, self._beam_sin = first._beam_cos, first._beam_sin
        self._noise_std, self._laser_range = first.laser_noise_std, first.laser_range
        self._vel_bound = first._vel_bound
        self._pose_low, self._pose_high = first._pose_low, first._pose_high
        self._weights = (first.progress_scale, first.collision_penalty, first.time_penalty, first.success_bonus)

    def _after_reset(self, i: int) -> None:
        env = self._env_list[i]
        self._phi[i] = env._phi
        self._last_pose[i] = env._last_pose
        self._last_cmd[i] = env._last_cmd
        self._read(i, reset=True)

    def _read(self, i: int, reset: bool = False) -> None:
        """Env ``i``'s physics state and speeds into the batch (``reset``: it was just reset)."""
        env = self._env_list[i]
        self._ready[i] = env._task_state is not None
        if self._ready[i]:
            self._load_physics(i, reset)
            self._warn_base[i] = env._warnings
            self._vmax[i], self._wmax[i] = env.max_linear_speed, env.max_angular_speed
            self._ray_pnt[i, 0, 2] = env._laser_z

    def _refresh_models(self) -> None:
        super()._refresh_models()
        self._ray_batch.set_models([env.model for env in self._env_list])

    def _write_back(self, i: int) -> None:
        if not self._ready[i]:
            return
        env = self._env_list[i]
        self._store_physics(i)
        env._last_cmd = self._last_cmd[i].copy()
        env._last_obs = {k: v[i].copy() for k, v in self._obs.items()}
        env._last_pose = self._last_pose[i].copy()

    # ------------------------------------------------------------------------------------
    def _physics(self, ids: np.ndarray, u: np.ndarray) -> None:
        """The single env's ``_advance`` and ``_check_physics`` for envs ``ids``: each substep
        rotates every env's command into the world frame with its current yaw, then steps the
        batch; then the new poses and velocities."""
        b, envs, n_ids = self._batch, self._env_list, len(ids)
        whole = n_ids == self.num_envs
        sel = slice(None) if whole else ids
        step_ids = None if whole else ids
        vmax = self._vmax[sel]
        vx, vy, wz = u[sel, 0] * vmax, u[sel, 1] * vmax, u[sel, 2] * self._wmax[sel]
        ctrl, qpos, ncon = self._b_ctrl, self._b_qpos, self._b_ncon
        collided = np.zeros(n_ids, np.bool_)
        for _ in range(self._n_sub):
            yaw = qpos[sel, self._qyaw].tolist()
            c = np.array(list(map(math.cos, yaw)))
            s = np.array(list(map(math.sin, yaw)))
            ctrl[sel, 0] = c * vx - s * vy
            ctrl[sel, 1] = s * vx + c * vy
            ctrl[sel, 2] = wz  # every substep: MuJoCo's reset after a bad state clears the controls
            b.step(step_ids)
            self._b_newer[sel] = True
            touching = ncon[sel]
            if np.count_nonzero(touching):  # the contacts of the envs touching something
                for j in np.flatnonzero((touching > 0) & ~collided):
                    self._store_physics(ids[j])
                    d = envs[ids[j]].data
                    collided[j] = bool((d.contact.dist[: d.ncon] < 1e-4).any())
        self._collided[sel] = collided
        self._last_cmd[sel] = u[sel]
        # the physics check (_check_physics): on whole arrays, then per env where it may fail
        errors = self._errors
        for i in ids:
            errors[i] = ""
        q, qv = qpos[sel], self._b_qvel[sel]
        suspect = self._b_warnings[sel].sum(axis=1) > self._warn_base[sel]
        if not (np.abs(q).max(initial=0.0) < 1e300 and np.abs(qv).max(initial=0.0) < 1e300):
            # a NaN or inf, or numbers whose sum may overflow (a NaN fails every comparison)
            suspect |= ~(np.abs(q).max(axis=1) < 1e300) | ~(np.abs(qv).max(axis=1) < 1e300)
        if np.count_nonzero(suspect):
            for i in ids[suspect]:
                self._store_physics(i)
                errors[i] = envs[i]._check_physics()
                self._warn_base[i] = envs[i]._warnings
        poses = self._poses
        poses[sel, 0], poses[sel, 1] = q[:, self._qx], q[:, self._qy]
        poses[sel, 2] = [(y + math.pi) % (2.0 * math.pi) - math.pi for y in q[:, self._qyaw]]  # _pose()
        self._qvel[sel] = qv[:, self._vadr]

    def _laser(self, ids: np.ndarray) -> None:
        """The single env's ``_cast`` for the envs ``ids``: the beam directions of the whole
        batch, all rays in one call of the ray batch (``mj_ray`` per beam on MuJoCo's threads,
        the same ranges as ``mj_multiRay`` within the laser's range: beyond it both read as no
        return), then each env's own noise draw."""
        whole = len(ids) == self.num_envs
        sel = slice(None) if whole else ids
        yaw = self._poses[sel, 2].tolist()
        c = np.array(list(map(math.cos, yaw)))
        s = np.array(list(map(math.sin, yaw)))
        self._cos[sel], self._sin[sel] = c, s
        bc, bs = self._beam_cos, self._beam_sin
        vec = self._vecs.reshape(self.num_envs, self._beams, 3)
        vec[sel, :, 0] = bc * c[:, None] - bs * s[:, None]
        vec[sel, :, 1] = bs * c[:, None] + bc * s[:, None]
        pnt = self._ray_pnt
        pnt[sel, 0, :2] = self._poses[sel, :2]
        r, _ = self._ray_batch.ray(pnt[sel], vec[sel], geomgroup=self._geomgroup, flg_static=True,
                                   bodyexclude=self._robot_body, ids=None if whole else ids)
        rng = self._laser_range
        r[(r < 0.0) | (r > rng)] = rng
        if self._noise_std > 0:
            envs, noise = self._env_list, self._noise
            for i in ids:
                envs[i].np_random.standard_normal(out=noise[i])
            r += noise[sel] * self._noise_std
        self._ranges[sel] = r

    def _step_envs(self, ids: np.ndarray, actions: np.ndarray) -> dict[str, Any]:
        envs = self._env_list
        self._take_back()
        for i in ids:
            env = envs[i]
            if not self._ready[i]:
                raise RuntimeError(f"env {i}: call reset() before step()")
            if env._physics_error:
                raise RuntimeError(f"env {i}: step() after a physics error ({env._physics_error}) truncated "
                                   "the episode; call reset() first")
        u = np.minimum(np.maximum(actions, -1.0), 1.0)
        self._dirty = True
        self._physics(ids, u)
        failed = [i for i in ids if self._errors[i]]
        ok = np.array([i for i in ids if not self._errors[i]], dtype=np.intp) if failed else ids
        infos = {}
        if len(ok):
            self._laser(ok)
            infos = self._conclude(ok, u)
        if failed:
            merge_infos(infos, self._fail(failed, u))
        return infos

    def _fail(self, ids: list[int], u: np.ndarray) -> dict[str, Any]:
        """Envs whose physics failed: the single env's own report from its last valid step."""
        def report(i: int):
            env = self._env_list[i]
            env._last_obs = {k: v[i].copy() for k, v in self._obs.items()}
            env._last_pose = self._last_pose[i].copy()
            return env._physics_failure(self._errors[i], u[i], bool(self._collided[i]))

        return self._reports(ids, report)

    def _conclude(self, ids: np.ndarray, u: np.ndarray) -> dict[str, Any]:
        """Tasks, rewards, observations and info of the envs ``ids`` whose physics went well."""
        n, envs, m = self.num_envs, self._env_list, len(ids)
        whole = m == n
        sel = slice(None) if whole else ids  # views for the whole batch, the usual case
        pose = self._poses[sel]
        c, s = self._cos[sel], self._sin[sel]
        qv = self._qvel[sel]
        speed = np.hypot(qv[:, 0], qv[:, 1]).tolist()

        # -- tasks (per env: pure scalar functions) ----------------------------------------
        phi, success, newly, progress = [0.0] * m, [False] * m, [False] * m, [0.0] * m
        tasks, targets, target_types, k = [None] * m, [None] * m, [None] * m, [0] * m
        index = self._index
        for j, i in enumerate(ids.tolist()):
            env = envs[i]
            comp = env._target
            st, phi[j], ok = update_task(env._task_state, comp, pose[j], speed[j], env.task_params)
            env._task_state = st
            newly[j] = ok and not env._success
            success[j] = env._success = ok
            env._phi = phi[j]
            progress[j], tasks[j], targets[j], target_types[j], k[j] = st.progress, st.task, comp.id, comp.type, \
                index[comp.id]
        phi, success, newly = np.array(phi), np.array(success), np.array(newly)

        # -- rewards -------------------------------------------------------------------------
        scale, coll_pen, time_pen, bonus = self._weights
        collided = self._collided[sel]
        t_progress = np.minimum(np.maximum(scale * (phi - self._phi[sel]), -1.0), 1.0)
        t_collision = np.where(collided, -coll_pen, 0.0)
        t_time = np.full(m, -time_pen)
        t_success = np.where(newly, bonus, 0.0)
        self._phi[sel] = phi
        self._rewards[sel] = sum_terms((t_progress, t_collision, t_time, t_success))
        self._terminations[sel] = success
        self._truncations[sel] = False

        # -- observations --------------------------------------------------------------------
        obs = self._obs
        obs["laser"][sel] = self._ranges[sel].clip(0.0, self._laser_range)
        vb = self._vel_bound
        vx = c * qv[:, 0] + s * qv[:, 1]
        vy = c * qv[:, 1] - s * qv[:, 0]
        vel = obs["velocity"]
        vel[sel, 0] = np.minimum(np.maximum(vx, -vb[0]), vb[0])
        vel[sel, 1] = np.minimum(np.maximum(vy, -vb[1]), vb[1])
        vel[sel, 2] = np.minimum(np.maximum(qv[:, 2], -vb[2]), vb[2])
        lo, hi = self._pose_low, self._pose_high
        op = obs["pose"]
        op[sel, 0] = np.minimum(np.maximum(pose[:, 0], lo[0]), hi[0])
        op[sel, 1] = np.minimum(np.maximum(pose[:, 1], lo[1]), hi[1])
        op[sel, 2] = pose[:, 2]
        obs["last_command"][sel] = u[sel]
        self._last_pose[sel] = pose

        # -- info, in the vector form ----------------------------------------------------------
        # each env's target point now (the single env's _info: target_point_xy, then the robot
        # frame); every candidate's when info["candidates"] is first read
        smap = self._smap
        target_map, target = [None] * m, [None] * m
        for j, ((x, y, _), cj, sj, kj) in enumerate(zip(pose.tolist(), c.tolist(), s.tolist(), k)):
            px, py = target_map[j] = smap.target_point_xy(kj, x, y)
            dx, dy = px - x, py - y
            target[j] = (dx * cj + dy * sj, dy * cj + dx * -sj)
        if whole:
            mask = np.ones(n, np.bool_)

            def full(values, dtype, shape=()):
                return np.array(values, dtype)  # a copy: the info owns its arrays

            def objects(values):
                out = np.empty(n, dtype=object)
                out[:] = values
                return out
        else:
            mask = np.zeros(n, np.bool_)
            mask[ids] = True

            def full(values, dtype, shape=()):
                out = np.zeros((n, *shape), dtype)
                out[ids] = values
                return out

            def objects(values):
                out = np.full(n, None, dtype=object)
                out[ids] = values
                return out

        def vector(d: dict) -> dict:
            out = {}
            for key, value in d.items():
                out[key], out[f"_{key}"] = value, mask.copy()
            return out

        names = self._cand_names.copy()  # each env's (ids, types): the same tuples, not sequences to unpack
        if not whole:
            names[:, ~mask] = None
        intent = vector({
            "task": objects(tasks),
            "target": objects(targets),
            "target_type": objects(target_types),
            "target_point": full(target, np.float64, (2,)),
            "target_point_map": full(target_map, np.float64, (2,)),
        })

        def candidate_arrays(pose=pose.copy(), c=c.copy(), s=s.copy()) -> dict:  # this step's, when read
            points_map = smap.target_points_map_batch(pose[:, :2])
            dx = points_map[..., 0] - pose[:, 0:1]
            dy = points_map[..., 1] - pose[:, 1:2]
            pts = np.empty(points_map.shape)
            pts[..., 0] = dx * c[:, None] + dy * s[:, None]
            pts[..., 1] = dy * c[:, None] - dx * s[:, None]
            return vector({"points": full(pts, np.float64, pts.shape[1:]),
                           "distances": full(np.hypot(pts[..., 0], pts[..., 1]), np.float64, pts.shape[1:2])})

        candidates = LazyDict(vector({"ids": names[0], "types": names[1]}), candidate_arrays)
        terms = vector({
            "progress": full(t_progress, np.float64),
            "collision": full(t_collision, np.float64),
            "time": full(t_time, np.float64),
            "success": full(t_success, np.float64),
        })
        return vector({
            "intent": intent,
            "candidates": candidates,
            "collision": full(collided, np.bool_),
            "success": full(success, np.bool_),
            "reward_terms": terms,
            "task_progress": full(progress, np.float64),
            "u_exec": full(u[sel], np.float64, (3,)),
        })

__all__ = ["IndoorTeleopVectorEnv"]
