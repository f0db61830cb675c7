"""Task features (pure numpy; no MuJoCo, no gymnasium).

Indoor (Gao, Kohlhaas, Zöllner, ICINCO 2016, Sec. 3.2): a task feature

    q = (s, theta, u) = (x_eta, y_eta, theta, v_x, v_y, v_omega)

joins the intentional target point ``s = (x_eta, y_eta)`` of a semantic component in the
robot frame (doorway centre; nearest surface point of an object or wall segment; centre of a
docking area), the joystick input ``u = (v_x, v_y, v_omega)`` in ``[-1, 1]^3`` (robot frame),
and ``theta``, the angle between the translational input ``u_xy = (v_x, v_y)`` and the vector
``r_s`` from the robot centre to ``s``.

Conventions (the paper does not state them; each is a documented choice):

* ``theta`` is the *signed* angle from ``r_s`` to ``u_xy``, counter-clockwise positive, in
  ``(-pi, pi]``: ``theta = atan2(r_s x u_xy, r_s . u_xy)``.
* Zero input: when ``|u_xy| < eps`` the direction is undefined and ``theta = 0`` (as if the
  operator pushed straight at the target); likewise when ``|r_s| < eps`` (robot on the
  target point). ``eps`` is a parameter (default ``1e-6``).

Excavator feature maps (input/observation vectors of the VGP-NBC paper) belong here too.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, NamedTuple

import numpy as np

#: column names of a task feature row
TASK_FEATURE_NAMES: tuple[str, ...] = ("x_eta", "y_eta", "theta", "v_x", "v_y", "v_omega")


def input_angle(target_point, u, *, eps: float = 1e-6) -> np.ndarray:
    """The signed angle theta from ``r_s`` (robot centre -> target point) to ``u_xy``.

    Args:
        target_point: ``(..., 2)`` target point(s) in the robot frame.
        u: ``(..., 2)`` or ``(..., 3)`` joystick command(s); only ``(v_x, v_y)`` is used.
        eps: below this norm of ``u_xy`` (or of ``r_s``) theta is defined as 0.

    Returns:
        ``theta`` in ``(-pi, pi]`` with the broadcast shape of the leading dimensions.
    """
    s = _as_points(target_point, "target_point")
    u = _as_commands(u, "u", min_dim=2)
    eps = _check_eps(eps)
    rx, ry = s[..., 0], s[..., 1]
    ux, uy = u[..., 0], u[..., 1]
    theta = np.arctan2(rx * uy - ry * ux, rx * ux + ry * uy)
    theta = np.where(theta <= -np.pi, theta + 2.0 * np.pi, theta)  # (-pi, pi]: -pi -> pi
    degenerate = (np.hypot(ux, uy) < eps) | (np.hypot(rx, ry) < eps)
    return np.where(degenerate, 0.0, theta)


def task_feature(target_point, u, *, eps: float = 1e-6) -> np.ndarray:
    """Task feature ``q = (x_eta, y_eta, theta, v_x, v_y, v_omega)`` (Gao et al. 2016, Sec. 3.2).

    Vectorised with numpy broadcasting over the leading dimensions: ``(2,)`` x ``(3,)`` ->
    ``(6,)``; candidates ``(M, 2)`` x one command ``(3,)`` -> ``(M, 6)``; a trajectory
    ``(N, 2)`` x ``(N, 3)`` -> ``(N, 6)``; ``(N, M, 2)`` x ``(N, 1, 3)`` -> ``(N, M, 6)``.

    Args:
        target_point: ``(..., 2)`` intentional target point(s) ``s`` in the robot frame (m).
        u: ``(..., 3)`` joystick command(s) ``(v_x, v_y, v_omega)`` in ``[-1, 1]``.
        eps: zero-input threshold for theta (see the module docstring).
    """
    s = _as_points(target_point, "target_point")
    u = _as_commands(u, "u", min_dim=3)
    theta = input_angle(s, u, eps=eps)
    shape = np.broadcast_shapes(s.shape[:-1], u.shape[:-1])
    out = np.empty(shape + (6,), dtype=np.float64)
    out[..., 0:2] = s
    out[..., 2] = theta
    out[..., 3:6] = u[..., :3]
    return out


class TaskFeatureSet(NamedTuple):
    """What :func:`task_features` returns.

    Attributes:
        X: ``(n, 6)`` features (``targets="ground_truth"``) or ``(n, M, 6)`` features of every
            candidate component (``targets="candidates"``); one row per way point.
        episode: ``(n,)`` episode index of each row (the trajectory id, e.g. for grouped
            cross-validation).
        step: ``(n,)`` step index of each row within its episode.
        labels: HIDDEN ground truth per row for evaluation only (``task``, ``target``,
            ``target_type``, and with candidates ``target_index`` into ``candidate_ids``,
            -1 if the target is not a candidate). Never feed it to the learner.
        candidate_ids: the M candidate ids (``targets="candidates"``), else ``()``.
    """

    X: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    labels: dict[str, np.ndarray]
    candidate_ids: tuple[str, ...] = ()


def task_features(
    dataset: Iterable[Any],
    targets: str = "ground_truth",
    command: str = "human",
    *,
    eps: float = 1e-6,
) -> TaskFeatureSet:
    """Turn recorded demonstrations into the feature matrix the learning code consumes.

    One row per way point (step) ``t`` of every episode: the target point seen with
    observation ``t`` and the command ``u_t`` issued at that observation.

    Args:
        dataset: a :class:`~sa_gym.data.DemoDataset` (or any iterable of episodes).
        targets: ``"ground_truth"`` — features from the ground-truth target component
            (the paper's training data: "task features computed from the groundtruth
            semantic components", unlabelled otherwise): ``X`` is ``(n, 6)``.
            ``"candidates"`` — features of every candidate component (what an online
            recogniser sees): ``X`` is ``(n, M, 6)``; all episodes must share the same
            candidate ids (one scenario: use ``dataset.filter(scenario=...)``).
        command: ``"human"`` — the operator's command (``Episode.actions``); ``"executed"``
            — the command that reached the robot (``Episode.executed``, after latency,
            drop or assistance blending and the env's clipping).
        eps: zero-input threshold for theta.

    Returns:
        :class:`TaskFeatureSet` ``(X, episode, step, labels, candidate_ids)``; ``labels`` is
        the hidden task/target ground truth, kept separate for evaluation only.
    """
    if targets not in ("ground_truth", "candidates"):
        raise ValueError(f"targets={targets!r} is not supported; use 'ground_truth' or 'candidates'")
    if command not in ("human", "executed"):
        raise ValueError(f"command={command!r} is not supported; use 'human' (the operator's command) "
                         "or 'executed' (the command that reached the robot)")
    _check_eps(eps)
    episodes = list(dataset)
    feats, ep_idx, steps = [], [], []
    labels: dict[str, list[np.ndarray]] = {"task": [], "target": [], "target_type": []}
    cand_ids: tuple[str, ...] | None = None
    if targets == "candidates":
        labels["target_index"] = []
    for i, ep in enumerate(episodes):
        n = ep.n_steps
        u = np.asarray(ep.actions if command == "human" else ep.executed, dtype=np.float64)
        if targets == "ground_truth":
            if "target_point" not in ep.ground_truth:
                raise ValueError(f"episode {i} has no ground_truth['target_point']; record it with "
                                 "DemonstrationRecorder on an env that reports info['intent']")
            feats.append(task_feature(ep.ground_truth["target_point"][:n], u, eps=eps))
        else:
            if "points" not in ep.candidates:
                raise ValueError(f"episode {i} has no candidates['points']; record it with "
                                 "DemonstrationRecorder on an env that reports info['candidates']")
            if cand_ids is None:
                cand_ids = ep.candidate_ids
            elif ep.candidate_ids != cand_ids:
                raise ValueError(f"episode {i} (scenario {ep.scenario!r}) has different candidate components "
                                 f"than episode 0; compute candidate features per scenario, e.g. "
                                 f"task_features(dataset.filter(scenario={ep.scenario!r}), 'candidates')")
            feats.append(task_feature(ep.candidates["points"][:n], u[:, None, :], eps=eps))
            tgt = ep.ground_truth.get("target")
            index = {c: k for k, c in enumerate(cand_ids)}
            labels["target_index"].append(
                np.full(n, -1, np.int64) if tgt is None else np.array([index.get(str(t), -1) for t in tgt[:n]],
                                                                      dtype=np.int64))
        ep_idx.append(np.full(n, i, dtype=np.int64))
        steps.append(np.arange(n, dtype=np.int64))
        for key in ("task", "target", "target_type"):
            v = ep.ground_truth.get(key)
            labels[key].append(np.full(n, "", dtype="<U1") if v is None else np.asarray(v[:n]).astype(str))
    if feats:
        X = np.concatenate(feats, axis=0)
    else:
        X = np.zeros((0, 6)) if targets == "ground_truth" else np.zeros((0, 0, 6))
    cat = {k: (np.concatenate(v) if v else np.zeros(0, dtype=np.int64 if k == "target_index" else "<U1"))
           for k, v in labels.items()}
    return TaskFeatureSet(
        X=X,
        episode=np.concatenate(ep_idx) if ep_idx else np.zeros(0, np.int64),
        step=np.concatenate(steps) if steps else np.zeros(0, np.int64),
        labels=cat,
        candidate_ids=tuple(cand_ids or ()),
    )


# ----------------------------------------------------------------------------------------
def _as_points(x, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] != 2:
        raise ValueError(f"{name} must have a last dimension of 2 (x, y in the robot frame), got shape {a.shape}")
    return a


def _as_commands(x, name: str, *, min_dim: int) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0 or a.shape[-1] < min_dim or a.shape[-1] > 3:
        want = "3 (v_x, v_y, v_omega)" if min_dim == 3 else "2 or 3 (v_x, v_y[, v_omega])"
        raise ValueError(f"{name} must have a last dimension of {want}, got shape {a.shape}")
    return a


def _check_eps(eps: float) -> float:
    if not (isinstance(eps, (int, float)) and np.isfinite(eps) and eps >= 0):
        raise ValueError(f"eps={eps!r} must be a finite number >= 0 (the zero-input threshold)")
    return float(eps)



# ========================================================================================
# Excavator feature maps (VGP-NBC paper, Sec. 4.1) -- separate from the indoor features above
#
# The paper's map: input x = (h, r, theta, bucket angle) (end-effector pin height, radius,
# swing angle, bucket angle; ``obs["end_effector"]`` + ``obs["bucket_angle"]``), observation
# y = the four actuator positions (``obs["actuator_pos"]``: swing motor angle and the boom,
# stick and bucket cylinder lengths). Note that y is a fixed kinematic function of x (the same
# in every phase), so a segmenter can only separate phases by the *region* of input space
# they visit. The alternative map: x = the same state, y = the operator's lever commands
# (swing, boom, stick, bucket), by default as a *direction* ``u / max(|u|, lever_floor)``,
# which is piecewise constant over a skilled operator's phases and independent of the pace.
# The third map: x = the same state, y = the *joint velocity direction* ``v / max(|v|, floor)``
# with ``v = obs["joint_vel"] / max joint speed`` (so each joint is in lever units). A phase of
# a loading cycle is a motion between two key poses, i.e. a direction of travel in joint space;
# the velocity is the motion itself, whereas the levers also carry the operator's corrections,
# which dominate the lever direction whenever the arm is nearly at rest (at every phase
# boundary, where one motion ends and the next begins). The velocity is observed for any
# operator (no access to its commands needed) and independent of the pace, like the levers.

#: the excavator feature maps (``feature_map`` argument)
EXCAVATOR_FEATURE_MAPS: tuple[str, ...] = ("paper", "levers", "velocity")
#: column names of the excavator input x (both maps)
EXCAVATOR_INPUT_NAMES: tuple[str, ...] = ("h", "r", "theta", "beta")
#: column names of the excavator observation y per map
EXCAVATOR_OUTPUT_NAMES: dict[str, tuple[str, ...]] = {
    "paper": ("swing_motor", "boom_cylinder", "stick_cylinder", "bucket_cylinder"),
    "levers": ("swing", "boom", "stick", "bucket"),
    "velocity": ("swing_vel", "boom_vel", "stick_vel", "bucket_vel"),
}
#: default scale of x (m, m, rad, rad): x is divided by it, so a kernel length scale of 1 is
#: 10 cm of pin motion or 0.5 rad of swing / bucket angle (a fixed choice, not fitted to data)
EXCAVATOR_INPUT_SCALE: tuple[float, ...] = (0.1, 0.1, 0.5, 0.5)
#: default scale of y per map (the cylinders move a few cm; levers are already in [-1, 1])
EXCAVATOR_OUTPUT_SCALE: dict[str, tuple[float, ...]] = {
    "paper": (0.5, 0.01, 0.01, 0.01),
    "levers": (1.0, 1.0, 1.0, 1.0),
    "velocity": (1.0, 1.0, 1.0, 1.0),
}
#: joint speeds (rad/s) that the ``"velocity"`` map divides ``obs["joint_vel"]`` by before taking
#: the direction: the excavator's full-lever speeds (``HydraulicsParams().max_speed``, checked by
#: a test), so a joint at full speed counts as much as a full lever
EXCAVATOR_JOINT_SPEED: tuple[float, ...] = (0.9, 0.6, 0.7, 1.2)


class ExcavatorFeatureSet(NamedTuple):
    """What :func:`excavator_feature_set` returns (one row per step of every episode).

    Attributes:
        X: ``(n, 4)`` scaled inputs; Y: ``(n, 4)`` scaled observations (see the map).
        pose: ``(n, 4)`` task-space pose ``(h, r, theta, beta)`` in SI units (unscaled).
        joint_pos: ``(n, 4)`` joint angles (rad).
        episode, step: ``(n,)`` episode index and step index of each row.
        labels: HIDDEN ground truth for evaluation only (``phase`` index and ``cycle`` per row,
            when the episodes were recorded with those ground-truth keys); never feed it to
            the learner.
    """

    X: np.ndarray
    Y: np.ndarray
    pose: np.ndarray
    joint_pos: np.ndarray
    episode: np.ndarray
    step: np.ndarray
    labels: dict[str, np.ndarray]


def excavator_pose(obs: Any) -> np.ndarray:
    """Task-space pose ``(h, r, theta, beta)`` from an observation dict (one step ``(4,)`` or
    recorded arrays ``(n, 4)``): ``end_effector`` followed by ``bucket_angle``."""
    try:
        ee = np.asarray(obs["end_effector"], dtype=np.float64)
        ba = np.asarray(obs["bucket_angle"], dtype=np.float64)
    except (KeyError, TypeError, IndexError) as exc:
        raise ValueError("obs must be an excavator observation dict with 'end_effector' and "
                         "'bucket_angle' (ExcavatorTruckLoadingEnv, or a recorded episode's "
                         "observations)") from exc
    if ee.shape[-1] != 3 or ba.shape[-1] != 1 or ee.shape[:-1] != ba.shape[:-1]:
        raise ValueError(f"end_effector must be (..., 3) and bucket_angle (..., 1) with the same leading "
                         f"shape, got {ee.shape} and {ba.shape}")
    return np.concatenate([ee, ba], axis=-1)


def excavator_features(
    obs: Any,
    action: Any = None,
    *,
    feature_map: str = "paper",
    input_scale: Any = EXCAVATOR_INPUT_SCALE,
    output_scale: Any = None,
    lever_normalize: str = "direction",
    lever_floor: float = 0.05,
    velocity_floor: float = 0.05,
    joint_speed: Any = EXCAVATOR_JOINT_SPEED,
) -> tuple[np.ndarray, np.ndarray]:
    """The excavator input ``x`` and observation ``y`` of one step or of recorded arrays.

    Args:
        obs: an excavator observation dict, per step (``(4,)``-style entries) or recorded
            (``(n, k)`` arrays; a recorded episode has ``n_steps + 1`` observations: pass
            the first ``n_steps`` rows to pair them with the actions).
        action: the levers issued at ``obs`` (``(4,)`` or ``(n, 4)``); needed for
            ``feature_map="levers"``, ignored for ``"paper"``.
        feature_map: ``"paper"`` (x = pose, y = actuator positions), ``"levers"``
            (x = pose, y = levers) or ``"velocity"`` (x = pose, y = joint velocity direction
            ``v / max(|v|, velocity_floor)``, ``v = obs["joint_vel"] / joint_speed``).
        input_scale: x is divided by it (``None``: SI units).
        output_scale: y is divided by it (``None``: :data:`EXCAVATOR_OUTPUT_SCALE` of the map).
        lever_normalize: ``"direction"`` (``u / max(|u|, lever_floor)``: unit direction of
            the lever vector, shrunk to zero below ``lever_floor``) or ``"none"`` (raw levers).
        lever_floor: see ``lever_normalize`` (> 0).
        velocity_floor: for ``"velocity"``: speeds (in units of ``joint_speed``) below it
            shrink the direction towards zero (> 0).
        joint_speed: for ``"velocity"``: per-joint speed scale (rad/s), default the
            full-lever speeds :data:`EXCAVATOR_JOINT_SPEED`.

    Returns:
        ``(X, Y)`` float64 arrays of the same leading shape, last dimension 4.
    """
    if feature_map not in EXCAVATOR_FEATURE_MAPS:
        raise ValueError(f"feature_map={feature_map!r} is not supported; use one of {EXCAVATOR_FEATURE_MAPS}")
    if lever_normalize not in ("direction", "none"):
        raise ValueError(f"lever_normalize={lever_normalize!r} must be 'direction' or 'none'")
    if not (isinstance(lever_floor, (int, float)) and np.isfinite(lever_floor) and lever_floor > 0):
        raise ValueError(f"lever_floor={lever_floor!r} must be a positive number (lever units)")
    if not (isinstance(velocity_floor, (int, float)) and np.isfinite(velocity_floor) and velocity_floor > 0):
        raise ValueError(f"velocity_floor={velocity_floor!r} must be a positive number (fraction of joint_speed)")
    X = excavator_pose(obs)
    if feature_map == "paper":
        try:
            Y = np.asarray(obs["actuator_pos"], dtype=np.float64)
        except (KeyError, TypeError) as exc:
            raise ValueError("feature_map='paper' needs obs['actuator_pos']") from exc
    elif feature_map == "velocity":
        try:
            V = np.asarray(obs["joint_vel"], dtype=np.float64)
        except (KeyError, TypeError) as exc:
            raise ValueError("feature_map='velocity' needs obs['joint_vel']") from exc
        V = V / _positive_scale(joint_speed, "joint_speed")
        Y = V / np.maximum(np.linalg.norm(V, axis=-1, keepdims=True), float(velocity_floor))
    else:
        if action is None:
            raise ValueError("feature_map='levers' needs the action (the four levers issued at obs)")
        Y = np.asarray(action, dtype=np.float64)
        if Y.shape != X.shape:
            raise ValueError(f"action shape {Y.shape} does not match the observation rows {X.shape}; "
                             "pass one (4,) lever vector per observation row")
        if lever_normalize == "direction":
            norm = np.linalg.norm(Y, axis=-1, keepdims=True)
            Y = Y / np.maximum(norm, float(lever_floor))
    if Y.shape != X.shape:
        raise ValueError(f"actuator_pos shape {Y.shape} does not match the pose rows {X.shape}")
    if input_scale is not None:
        X = X / _positive_scale(input_scale, "input_scale")
    scale = EXCAVATOR_OUTPUT_SCALE[feature_map] if output_scale is None else output_scale
    return X, Y / _positive_scale(scale, "output_scale")


def excavator_feature_set(dataset: Iterable[Any], feature_map: str = "paper", **kwargs: Any) -> ExcavatorFeatureSet:
    """Features of every step of recorded excavator episodes (observation ``t`` with action ``t``).

    Args:
        dataset: a :class:`~sa_gym.data.DemoDataset` (or any iterable of episodes) recorded
            on ``sa_gym/ExcavatorTruckLoading-v0``; hidden labels are read from
            ``ground_truth["phase_index"]`` / ``["cycle"]`` when present (else ``infos``).
        feature_map, **kwargs: see :func:`excavator_features`.
    """
    Xs, Ys, P, Q, E, S = [], [], [], [], [], []
    labels: dict[str, list[np.ndarray]] = {"phase": [], "cycle": []}
    for i, ep in enumerate(dataset):
        n = ep.n_steps
        obs = {k: np.asarray(v)[:n] for k, v in ep.observations.items()}
        X, Y = excavator_features(obs, np.asarray(ep.actions)[:n], feature_map=feature_map, **kwargs)
        Xs.append(X)
        Ys.append(Y)
        P.append(excavator_pose(obs))
        Q.append(np.asarray(obs.get("joint_pos", np.full((n, 4), np.nan)), dtype=np.float64))
        E.append(np.full(n, i, dtype=np.int64))
        S.append(np.arange(n, dtype=np.int64))
        for key, src in (("phase", "phase_index"), ("cycle", "cycle")):
            v = ep.ground_truth.get(src, ep.infos.get(src))
            labels[key].append(np.full(n, -1, np.int64) if v is None else np.asarray(v[:n], dtype=np.int64))

    def cat(parts, shape):
        return np.concatenate(parts) if parts else np.zeros(shape)

    return ExcavatorFeatureSet(
        X=cat(Xs, (0, 4)), Y=cat(Ys, (0, 4)), pose=cat(P, (0, 4)), joint_pos=cat(Q, (0, 4)),
        episode=cat(E, (0,)).astype(np.int64), step=cat(S, (0,)).astype(np.int64),
        labels={k: cat(v, (0,)).astype(np.int64) for k, v in labels.items()},
    )


def _positive_scale(scale: Any, name: str) -> np.ndarray:
    a = np.asarray(scale, dtype=np.float64)
    if a.shape not in ((), (4,)) or not np.all(np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"{name}={scale!r} must be a positive number or 4 positive numbers")
    return a

__all__ = ["TASK_FEATURE_NAMES", "TaskFeatureSet", "input_angle", "task_feature", "task_features",
           "EXCAVATOR_FEATURE_MAPS", "EXCAVATOR_INPUT_NAMES", "EXCAVATOR_INPUT_SCALE", "EXCAVATOR_OUTPUT_NAMES",
           "EXCAVATOR_OUTPUT_SCALE", "EXCAVATOR_JOINT_SPEED", "ExcavatorFeatureSet", "excavator_features", "excavator_feature_set",
           "excavator_pose"]
