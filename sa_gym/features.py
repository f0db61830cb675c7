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
            drop or assistance blending).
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


__all__ = ["TASK_FEATURE_NAMES", "TaskFeatureSet", "input_angle", "task_feature", "task_features"]
