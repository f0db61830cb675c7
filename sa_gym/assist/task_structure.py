"""Learned task structure of segmented demonstrations, and flash cards (excavator paper Sec. 4).

The paper turns the VGP-NBC clusters of expert demonstrations into instructions: "across
multiple demonstrations, sequence of these clusters is identified, which was then associated
with the end-effector poses" (Sec. 4.1); the flash cards "depicted the current pose as well as
the target pose, along with the required control actuation" (Sec. 4.2, Fig. 6).
:class:`TaskStructure` holds exactly that, learned from segment labels (no ground truth):

* the cluster sequence: ``transition_counts_[a, b]`` counts the segments of cluster ``a``
  directly followed by a segment of cluster ``b`` (within a demonstration); ``next_`` is the
  most frequent successor of each cluster and ``order_`` the most likely cycle, followed from
  the most frequent first cluster;
* each cluster's *end pose* (mean task-space pose ``(h, r, theta, beta)`` at the last sample of
  its segments, the pose the primitive heads for) and *start pose* (at the first samples);
* per cluster a Gaussian of the (scaled) poses of its samples, used to re-identify the cluster
  of a stretch of a new stream (:meth:`score_poses`; the hint wrapper also accepts the
  segmenter's own models);
* the flash card (:meth:`flash_card`) for a state and a cluster: the target pose (the
  cluster's end pose, or the next cluster's once it is reached), the lever directions towards
  it and the progress;
* the *segment sequence* of a typical demonstration (:attr:`TaskStructure.sequence_clusters_`,
  the paper's "sequence of these clusters ... associated with the end-effector poses"): one
  step per segment, in order, with the segment's end pose averaged over the demonstrations of
  the same length, and -- when bucket fills are given -- the fill at its start and end. A
  cluster that occurs twice in a cycle (a swing out and back, say) is two steps with two end
  poses, and the dig poses of a later cycle are those of the demonstrations' later cycle (the
  pile is lower by then), which a cluster-to-cluster chain cannot express.
  :meth:`TaskStructure.sequence_advance` moves along it: a step is done when its end pose is
  reached and, for a step that fills the bucket, the bucket holds at least ``fill_fraction``
  of the fill the step added in the demonstrations (otherwise: back to the previous step, to
  approach again); a step that empties the bucket is done once it is emptied that far; a
  bucket that loses three quarters of its load in a carrying step (a spill) sends the sequence back to the
  approach before the last filling step. After the last step the sequence loops to the step
  after the first emptying step (the next cycle).

Lever directions: the levers command joint velocities (swing, boom, stick, bucket), so the
direction of lever ``j`` is ``sign(q*_j - q_j)`` with ``q*`` the target's joint angles (the
closed-form IK :func:`~sa_gym.envs.excavator.model.joint_angles_from_pose`), and 0 inside the
deadband ``|q*_j - q_j| <= lever_deadband``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sa_gym.envs.excavator.model import ExcavatorGeometry, joint_angles_from_pose
from sa_gym.features import EXCAVATOR_INPUT_SCALE

__all__ = ["FlashCard", "TaskStructure", "bucket_fills"]


@dataclass(frozen=True)
class FlashCard:
    """One instruction: where the operator is in the task and what to do next.

    Attributes:
        cluster: the cluster (motion primitive) the card is for.
        next_cluster: the cluster expected after it.
        target_pose: ``(4,)`` task-space target ``(h, r, theta, beta)`` (m, m, rad, rad).
        target_joint_pos: ``(4,)`` its joint angles (IK).
        levers: ``(4,)`` lever directions in ``{-1, 0, 1}`` (swing, boom, stick, bucket).
        progress: in ``[0, 1]``, the fraction of the way from the primitive's start pose to
            the target covered (joint space, max-norm).
        reached: whether the state is within ``reach_tolerance`` of the cluster's end pose
            (the card then already shows the next cluster's target).
    """

    cluster: int
    next_cluster: int
    target_pose: np.ndarray
    target_joint_pos: np.ndarray
    levers: np.ndarray
    progress: float
    reached: bool


def bucket_fills(demos) -> list[np.ndarray]:
    """The observed bucket fill (``obs["bucket_fill"]``) of every step of every excavator
    demonstration: the ``fills`` of :meth:`TaskStructure.from_segmentation`."""
    return [np.asarray(ep.observations["bucket_fill"][:ep.n_steps], dtype=np.float64).reshape(-1) for ep in demos]


class TaskStructure:
    """Cluster order, end poses and flash cards learned from segmented demonstrations.

    Build it with :meth:`from_segmentation`. Everything is plain numpy (it pickles).

    Attributes:
        clusters_: ``(K,)`` cluster ids (the segmenter's labels that occur in the data).
        transition_counts_: ``(K, K)`` segment-to-segment transition counts (rows: from).
        start_counts_: ``(K,)`` how often each cluster opens a demonstration.
        next_: ``(K,)`` index of the most frequent successor of each cluster (itself if it
            was never followed by another cluster).
        order_: tuple of cluster ids, the most likely cycle (see the module docstring).
        end_poses_, start_poses_: ``(K, 4)`` mean task-space poses at the segments' ends and
            starts; end_joint_pos_, start_joint_pos_: their joint angles (IK).
        pose_means_, pose_covs_: per-cluster Gaussian of the scaled poses of its samples.
        n_segments_: ``(K,)`` segments per cluster.
        sequence_clusters_, sequence_end_poses_, sequence_end_joint_pos_: ``(S,)`` cluster and
            ``(S, 4)`` end poses of the S steps of the segment sequence (module docstring);
            sequence_start_fill_, sequence_end_fill_: ``(S,)`` mean bucket fills (NaN without
            fills); sequence_kinds_: ``(S,)`` +1 fills / -1 empties / 0; sequence_loop_: the
            step after the last one; n_sequence_demos_: demonstrations averaged.
        segmenter: optional fitted segmenter (e.g. :class:`~sa_gym.learning.VGPNBC`) whose
            models index like ``clusters_`` values; feature_kwargs: how its features were made.
    """

    def __init__(self, *, lever_deadband: float = 0.05, reach_tolerance: float = 0.12,
                 pose_scale: Sequence[float] = EXCAVATOR_INPUT_SCALE, min_segment_length: int = 3,
                 fill_fraction: float = 0.1, geometry: ExcavatorGeometry | None = None):
        if not (math.isfinite(lever_deadband) and lever_deadband >= 0):
            raise ValueError(f"lever_deadband={lever_deadband!r} must be >= 0 rad")
        if not (math.isfinite(reach_tolerance) and reach_tolerance > 0):
            raise ValueError(f"reach_tolerance={reach_tolerance!r} must be > 0 rad")
        if isinstance(min_segment_length, bool) or int(min_segment_length) != min_segment_length \
                or min_segment_length < 1:
            raise ValueError(f"min_segment_length={min_segment_length!r} must be a positive integer")
        scale = np.asarray(pose_scale, dtype=np.float64)
        if scale.shape != (4,) or np.any(~np.isfinite(scale)) or np.any(scale <= 0):
            raise ValueError(f"pose_scale={pose_scale!r} must be 4 positive numbers (m, m, rad, rad)")
        if not (math.isfinite(fill_fraction) and 0 < fill_fraction <= 1):
            raise ValueError(f"fill_fraction={fill_fraction!r} must be in (0, 1]")
        self.fill_fraction = float(fill_fraction)
        self.lever_deadband = float(lever_deadband)
        self.reach_tolerance = float(reach_tolerance)
        self.pose_scale = scale
        self.min_segment_length = int(min_segment_length)
        self.geometry = geometry if geometry is not None else ExcavatorGeometry()
        self.segmenter = None
        self.feature_kwargs: dict = {}

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_demonstrations(cls, demos, config: Mapping[str, Any] | None = None, **kwargs) -> TaskStructure:
        """Learn the structure from recorded excavator demonstrations without labels, as in the
        excavator paper: one segmenter runs online over the demonstrations, one after the other
        (:func:`~sa_gym.assist.segmentation.segment_demos` with ``config``, by default
        ``DEFAULT_SEGMENTERS["velocity"]``); its labels, the poses and the observed bucket
        fills become the structure (:meth:`from_segmentation`), which keeps the fitted
        segmenter and its feature settings for re-identification (``structure.segmenter``).
        ``kwargs`` are constructor arguments."""
        from sa_gym.assist.segmentation import DEFAULT_SEGMENTERS, segment_demos

        config = DEFAULT_SEGMENTERS["velocity"] if config is None else config
        seg, fs, lab = segment_demos(demos, config)
        eps = np.unique(fs.episode)
        return cls.from_segmentation([np.asarray(lab[fs.episode == e], dtype=np.int64) for e in eps],
                                     [fs.pose[fs.episode == e] for e in eps], fills=bucket_fills(demos), segmenter=seg,
                                     feature_kwargs=dict(config["features"]), **kwargs)

    @classmethod
    def from_segmentation(
        cls,
        labels: Sequence[np.ndarray] | np.ndarray,
        poses: Sequence[np.ndarray] | np.ndarray,
        *,
        fills: Sequence[np.ndarray] | np.ndarray | None = None,
        segmenter=None,
        feature_kwargs: dict | None = None,
        **kwargs,
    ) -> TaskStructure:
        """Learn the structure from per-demonstration segment labels and poses.

        Args:
            labels: one ``(n_i,)`` integer label array per demonstration (e.g. the
                ``labels_`` of a VGP-NBC run over the demonstration), or one array for a
                single demonstration.
            poses: the matching ``(n_i, 4)`` task-space poses ``(h, r, theta, beta)``
                (:func:`~sa_gym.features.excavator_pose` of the observations).
            fills: optional matching ``(n_i,)`` bucket fills (``obs["bucket_fill"]``, an
                observed quantity); they make the segment sequence fill-aware (module
                docstring). Without them a sequence step is done when its pose is reached.
            segmenter: optional fitted segmenter kept for online re-identification.
            feature_kwargs: the :func:`~sa_gym.features.excavator_features` arguments the
                segmenter was fed with (kept with it).
            **kwargs: constructor arguments (``lever_deadband``, ``reach_tolerance``,
                ``pose_scale``, ``min_segment_length``, ``geometry``).

        Segments shorter than ``min_segment_length`` samples are merged into the segment
        before them (a one-sample blip is not a primitive).
        """
        self = cls(**kwargs)
        if isinstance(labels, np.ndarray) and labels.ndim == 1:
            labels, poses = [labels], [poses]
            fills = None if fills is None else [fills]
        labels = [np.asarray(lab) for lab in labels]
        poses = [np.asarray(p, dtype=np.float64) for p in poses]
        if fills is not None:
            fills = [np.asarray(f, dtype=np.float64).reshape(-1) for f in fills]
            if len(fills) != len(labels) or any(f.shape != (lab.shape[0],) or not np.all(np.isfinite(f))
                                                for f, lab in zip(fills, labels)):
                raise ValueError("fills must hold one finite (n_i,) bucket-fill array per demonstration, "
                                 "matching labels")
        if len(labels) != len(poses) or not labels:
            raise ValueError(f"labels and poses must be non-empty lists of the same length, got "
                             f"{len(labels)} and {len(poses)} demonstrations")
        for i, (lab, p) in enumerate(zip(labels, poses)):
            if lab.ndim != 1 or not np.issubdtype(lab.dtype, np.integer):
                raise ValueError(f"labels[{i}] must be a 1-D integer array, got {lab.dtype} {lab.shape}")
            if p.shape != (lab.shape[0], 4) or not np.all(np.isfinite(p)):
                raise ValueError(f"poses[{i}] must be a finite ({lab.shape[0]}, 4) array (h, r, theta, beta), "
                                 f"got shape {p.shape}")
            if lab.shape[0] == 0:
                raise ValueError(f"labels[{i}] is empty; pass demonstrations with at least one sample")
        segs = [self._segments(lab) for lab in labels]
        ids = np.unique(np.concatenate([[s[0] for s in ss] for ss in segs]))
        index = {int(c): k for k, c in enumerate(ids)}
        K = len(ids)
        trans = np.zeros((K, K), dtype=np.int64)
        starts = np.zeros(K, dtype=np.int64)
        ends = [[] for _ in range(K)]
        begins = [[] for _ in range(K)]
        samples = [[] for _ in range(K)]
        for ss, p in zip(segs, poses):
            starts[index[ss[0][0]]] += 1
            for j, (c, a, b) in enumerate(ss):
                k = index[c]
                ends[k].append(p[b - 1])
                begins[k].append(p[a])
                samples[k].append(p[a:b] / self.pose_scale)
                if j + 1 < len(ss):
                    trans[k, index[ss[j + 1][0]]] += 1
        self.clusters_ = ids.astype(np.int64)
        self.transition_counts_ = trans
        self.start_counts_ = starts
        self.n_segments_ = np.array([len(e) for e in ends], dtype=np.int64)
        self.end_poses_ = np.array([np.mean(e, axis=0) for e in ends])
        self.start_poses_ = np.array([np.mean(e, axis=0) for e in begins])
        self.end_joint_pos_ = np.array([self._ik(p) for p in self.end_poses_])
        self.start_joint_pos_ = np.array([self._ik(p) for p in self.start_poses_])
        nxt = np.arange(K)
        for k in range(K):
            if trans[k].sum() > 0:
                nxt[k] = int(np.argmax(trans[k]))
        self.next_ = nxt
        self.order_ = self._cycle(int(np.argmax(starts)))
        means, covs = [], []
        for k in range(K):
            Z = np.concatenate(samples[k])
            means.append(Z.mean(axis=0))
            C = np.cov(Z.T) if Z.shape[0] > 1 else np.zeros((4, 4))
            covs.append(C + 1e-2 * np.eye(4))  # floor: std 0.1 scale units (1 cm, 0.05 rad)
        self.pose_means_ = np.array(means)
        self.pose_covs_ = np.array(covs)
        self._prec = np.linalg.inv(self.pose_covs_)
        self._logdet = np.linalg.slogdet(self.pose_covs_)[1]
        self.segmenter = segmenter
        self.feature_kwargs = dict(feature_kwargs or {})
        self._build_sequence(segs, poses, fills)
        return self

    def _build_sequence(self, segs, poses, fills) -> None:
        """The segment sequence of the typical demonstration (module docstring)."""
        counts = np.array([len(ss) for ss in segs])
        vals, freq = np.unique(counts, return_counts=True)
        n = int(vals[np.argmax(freq)])  # the most common number of segments (ties: fewest)
        keep = [i for i, c in enumerate(counts) if c == n]
        ref = segs[keep[0]]
        self.sequence_clusters_ = np.array([c for c, _, _ in ref], dtype=np.int64)
        self.sequence_end_poses_ = np.array([np.mean([poses[i][segs[i][j][2] - 1] for i in keep], axis=0)
                                             for j in range(n)])
        self.sequence_end_joint_pos_ = np.array([self._ik(p) for p in self.sequence_end_poses_])
        self.sequence_start_pose_ = np.mean([poses[i][0] for i in keep], axis=0)
        self.n_sequence_demos_ = len(keep)
        self.sequence_kinds_ = np.zeros(n, dtype=np.int64)
        if fills is None:
            self.sequence_start_fill_ = np.full(n, np.nan)
            self.sequence_end_fill_ = np.full(n, np.nan)
            self.sequence_loop_ = 0
            return
        self.sequence_start_fill_ = np.array([np.mean([fills[i][segs[i][j][1]] for i in keep]) for j in range(n)])
        self.sequence_end_fill_ = np.array([np.mean([fills[i][segs[i][j][2] - 1] for i in keep]) for j in range(n)])
        # a step fills/empties when its fill changes by more than a quarter of the largest fill
        self._fill_big = 0.25 * max(float(np.max(self.sequence_end_fill_)), 1e-9)
        d = self.sequence_end_fill_ - self.sequence_start_fill_
        self.sequence_kinds_ = np.where(d > self._fill_big, 1, np.where(d < -self._fill_big, -1, 0)).astype(np.int64)
        emptying = np.flatnonzero(self.sequence_kinds_ < 0)
        self.sequence_loop_ = int(emptying[0] + 1) % n if emptying.size else 0

    # ------------------------------------------------------------------ segment sequence
    @property
    def n_steps(self) -> int:
        """Steps of the segment sequence."""
        self._check_fitted()
        return int(self.sequence_clusters_.shape[0])

    def sequence_kinds(self) -> np.ndarray:
        """Per step: +1 fills the bucket, -1 empties it, 0 neither (or no fills known). A step
        fills/empties when its fill changes by more than a quarter of the largest fill seen."""
        self._check_fitted()
        return self.sequence_kinds_.copy()

    def sequence_advance(self, step: int, joint_pos, fill: float | None = None) -> int:
        """The sequence step after observing ``joint_pos`` (rad) and bucket ``fill`` in
        ``step`` (module docstring): the same step, the next one, or one back (retry / spill)."""
        self._check_fitted()
        n = self.n_steps
        step = int(step)
        if not 0 <= step < n:
            raise ValueError(f"step={step!r} must be in [0, {n})")
        q = self._joint(joint_pos)
        reached = float(np.max(np.abs(self.sequence_end_joint_pos_[step] - q))) <= self.reach_tolerance
        kind = self.sequence_kinds_
        nxt = step + 1 if step + 1 < n else self.sequence_loop_
        if fill is None or not np.isfinite(self.sequence_end_fill_[step]):
            return nxt if reached else step
        f0, f1 = self.sequence_start_fill_[step], self.sequence_end_fill_[step]
        goal = f0 + self.fill_fraction * (f1 - f0)
        if kind[step] > 0:
            if reached:
                return nxt if fill >= goal else max(step - 1, 0)
            return step
        if kind[step] < 0:
            return nxt if fill <= f0 + (1 - self.fill_fraction) * (f1 - f0) else step
        loaded = f0 > self._fill_big
        if loaded and fill < 0.25 * f0:  # spilled while carrying: approach and dig again
            fills_before = np.flatnonzero(kind[:step] > 0)
            if fills_before.size:
                return max(int(fills_before[-1]) - 1, 0)
        return nxt if reached else step

    def sequence_card(self, joint_pos, step: int) -> FlashCard:
        """The card of sequence ``step``: its end pose, the levers towards it, the progress
        from the previous step's end pose (``cluster`` is the step's cluster)."""
        self._check_fitted()
        q = self._joint(joint_pos)
        n = self.n_steps
        step = int(step)
        target = self.sequence_end_joint_pos_[step]
        start = self.sequence_end_joint_pos_[step - 1] if step > 0 else self._ik(self.sequence_start_pose_)
        span = float(np.max(np.abs(target - start)))
        left = float(np.max(np.abs(target - q)))
        progress = 1.0 if span <= 1e-9 else float(np.clip(1.0 - left / span, 0.0, 1.0))
        return FlashCard(
            cluster=int(self.sequence_clusters_[step]),
            next_cluster=int(self.sequence_clusters_[(step + 1) % n]),
            target_pose=self.sequence_end_poses_[step].copy(),
            target_joint_pos=target.copy(),
            levers=self.lever_directions(q, target),
            progress=progress,
            reached=left <= self.reach_tolerance,
        )

    def _segments(self, lab: np.ndarray) -> list[tuple[int, int, int]]:
        """Maximal runs ``(label, start, stop)``; runs shorter than the minimum join the previous."""
        b = np.r_[0, np.flatnonzero(lab[1:] != lab[:-1]) + 1, lab.shape[0]]
        runs: list[list[int]] = []
        for a, e in zip(b[:-1], b[1:]):
            c = int(lab[a])
            if runs and (e - a < self.min_segment_length or runs[-1][0] == c):
                runs[-1][2] = int(e)
            else:
                runs.append([c, int(a), int(e)])
        return [tuple(r) for r in runs]

    def _cycle(self, start: int) -> tuple[int, ...]:
        seen, k = [], start
        while k not in seen:
            seen.append(k)
            k = int(self.next_[k])
        return tuple(int(self.clusters_[i]) for i in seen)

    def _ik(self, pose: np.ndarray) -> np.ndarray:
        q = joint_angles_from_pose(*(float(v) for v in pose), self.geometry)
        rng = self.geometry.joint_ranges
        return np.clip(q, rng[:, 0], rng[:, 1])

    # ------------------------------------------------------------------ queries
    @property
    def n_clusters(self) -> int:
        self._check_fitted()
        return int(self.clusters_.shape[0])

    def index_of(self, cluster: int) -> int:
        """Row of ``cluster`` in the ``*_`` arrays (``ValueError`` for an unknown id)."""
        self._check_fitted()
        hits = np.flatnonzero(self.clusters_ == int(cluster))
        if hits.size == 0:
            raise ValueError(f"cluster {cluster!r} is not in this structure; known clusters: "
                             f"{self.clusters_.tolist()}")
        return int(hits[0])

    def next_cluster(self, cluster: int) -> int:
        """The most frequent successor of ``cluster`` (its id)."""
        return int(self.clusters_[self.next_[self.index_of(cluster)]])

    def predecessors(self, cluster: int) -> tuple[int, ...]:
        """Clusters whose most frequent successor is ``cluster``."""
        k = self.index_of(cluster)
        return tuple(int(self.clusters_[i]) for i in np.flatnonzero(self.next_ == k) if i != k)

    def score_poses(self, poses: np.ndarray) -> np.ndarray:
        """Log-density of each pose (rows ``(h, r, theta, beta)``) under each cluster's pose
        Gaussian, shape ``(n, K)`` (columns in ``clusters_`` order)."""
        self._check_fitted()
        Z = np.atleast_2d(np.asarray(poses, dtype=np.float64)) / self.pose_scale
        D = Z[:, None, :] - self.pose_means_[None, :, :]
        m = np.einsum("nki,kij,nkj->nk", D, self._prec, D)
        return -0.5 * (m + self._logdet[None, :] + 4 * math.log(2 * math.pi))

    def identify(self, poses: np.ndarray) -> int:
        """The cluster id whose pose model best explains the stretch ``poses`` (summed score)."""
        return int(self.clusters_[int(np.argmax(self.score_poses(poses).sum(axis=0)))])

    def reached(self, joint_pos, cluster: int) -> bool:
        """Every joint within ``reach_tolerance`` of ``cluster``'s end pose."""
        q = self._joint(joint_pos)
        return bool(np.max(np.abs(self.end_joint_pos_[self.index_of(cluster)] - q)) <= self.reach_tolerance)

    def lever_directions(self, joint_pos, target_joint_pos) -> np.ndarray:
        """``sign(q* - q)`` per lever (swing, boom, stick, bucket), 0 within the deadband."""
        d = np.asarray(target_joint_pos, dtype=np.float64) - self._joint(joint_pos)
        out = np.sign(d)
        out[np.abs(d) <= self.lever_deadband] = 0.0
        return out

    def flash_card(self, joint_pos, cluster: int) -> FlashCard:
        """The card for a state (``joint_pos``, rad) in ``cluster``.

        The target is the cluster's end pose; once it is reached (:meth:`reached`) the card
        shows the next cluster's end pose instead (``reached=True``).
        """
        q = self._joint(joint_pos)
        k = self.index_of(cluster)
        reached = self.reached(q, cluster)
        card_k = int(self.next_[k]) if reached else k
        start = self.start_joint_pos_[card_k] if not reached else self.end_joint_pos_[k]
        target = self.end_joint_pos_[card_k]
        span = float(np.max(np.abs(target - start)))
        left = float(np.max(np.abs(target - q)))
        progress = 1.0 if span <= 1e-9 else float(np.clip(1.0 - left / span, 0.0, 1.0))
        return FlashCard(
            cluster=int(self.clusters_[card_k]),
            next_cluster=int(self.clusters_[self.next_[card_k]]),
            target_pose=self.end_poses_[card_k].copy(),
            target_joint_pos=target.copy(),
            levers=self.lever_directions(q, target),
            progress=progress,
            reached=reached,
        )

    def summary(self) -> dict:
        """JSON-friendly description (order, transitions, end poses)."""
        self._check_fitted()
        return {
            "clusters": self.clusters_.tolist(),
            "order": list(self.order_),
            "transition_counts": self.transition_counts_.tolist(),
            "n_segments": self.n_segments_.tolist(),
            "end_poses": self.end_poses_.tolist(),
            "sequence": self.sequence_clusters_.tolist(),
            "sequence_end_poses": self.sequence_end_poses_.tolist(),
            "sequence_end_fill": [None if not np.isfinite(f) else float(f) for f in self.sequence_end_fill_],
            "sequence_kinds": self.sequence_kinds().tolist(),
            "sequence_loop": int(self.sequence_loop_),
        }

    # ------------------------------------------------------------------ helpers
    def _check_fitted(self) -> None:
        if not hasattr(self, "clusters_"):
            raise RuntimeError("this TaskStructure is empty; build it with TaskStructure.from_segmentation(...)")

    def _joint(self, joint_pos) -> np.ndarray:
        self._check_fitted()
        q = np.asarray(joint_pos, dtype=np.float64).reshape(-1)
        if q.shape != (4,) or not np.all(np.isfinite(q)):
            raise ValueError(f"joint_pos must be 4 finite joint angles (swing, boom, stick, bucket), got {q!r}")
        return q

    def __repr__(self) -> str:
        if not hasattr(self, "clusters_"):
            return "TaskStructure(empty)"
        return f"TaskStructure(n_clusters={self.n_clusters}, order={self.order_})"
