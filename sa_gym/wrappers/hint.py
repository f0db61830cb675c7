"""`SubgoalHintWrapper`: flash-card hints from a learned task structure (excavator paper Sec. 4.2).

The paper's instruction framework "is founded upon the on-line re-identification of clusters,
coupled with the learned sequence of clusters for a given task and the corresponding
end-effector poses"; its flash cards show the current pose, the target pose and the required
control actuation. This wrapper computes such a card at every step from a
:class:`~sa_gym.assist.TaskStructure` -- without the environment's ground truth -- and adds it
to the observation.
"""

from __future__ import annotations

from collections import deque

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sa_gym.envs._contract import check_action
from sa_gym.features import excavator_features, excavator_pose

_MODES = ("pose+levers", "pose", "none")
_REIDENTIFY = ("pose", "segmenter")
_TRACK = ("sequence", "cluster")


class SubgoalHintWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Add ``obs[hint_key]`` = (target pose (4,), lever directions (4,), progress (1,)).

    Layout of the ``(9,)`` float32 hint: ``[h, r, theta, beta]`` of the target pose (task
    space, so :class:`~sa_gym.operators.excavator.GuidedExcavatorNovice` reads
    ``obs["hint"][0:4]``), the lever directions in ``{-1, 0, 1}`` (swing, boom, stick, bucket),
    and the progress in ``[0, 1]`` towards the target.

    Online tracking (no ground truth), at every ``reset``/``step``, ``track="sequence"``
    (default): the card walks the structure's segment sequence
    (:meth:`TaskStructure.sequence_advance`: a step ends when its end pose is reached, with the
    bucket fill ``obs["bucket_fill"]`` checked for the steps that fill or empty the bucket; a
    step back to approach again after an empty dig or a spill); ``reset`` starts at step 0 (every
    episode starts from the demonstrations' start). ``info["hint_step"]`` is the step.

    ``track="cluster"``: a cluster-to-cluster chain, each cluster with one end pose:

    1. *advance*: when the arm has reached the current cluster's end pose
       (:meth:`TaskStructure.reached`), the card moves on to the next cluster of the learned
       sequence;
    2. *re-identification*: otherwise the last ``window`` samples are scored against every
       cluster -- ``reidentify="pose"``: the structure's per-cluster pose models
       (:meth:`TaskStructure.score_poses`); ``"segmenter"``: the fitted segmenter's models
       (``structure.segmenter.score_models`` on the features ``structure.feature_kwargs`` of
       the observed states and levers) -- and the card switches to the best cluster ``r`` when
       it beats the current one by more than ``margin`` nats per sample, unless ``r`` is a
       predecessor of the current cluster (right after an advance the window still shows the
       finished primitive).

    At ``reset`` the cluster is re-identified from the first observation (then advanced if its
    end pose is already reached).

    Modes (ablations; the space is the same): ``"pose+levers"`` (everything), ``"pose"``
    (target pose and progress; levers zero), ``"none"`` (all zeros). ``info`` always carries
    the telemetry ``hint_cluster``, ``hint_target_pose``, ``hint_levers``, ``hint_progress``
    of the tracker. (A guided novice needs a mode with the pose.)

    A received action that is not an array of real numbers of the action space's shape (bool,
    complex, string) or holds NaN or inf raises ``TypeError`` / ``ValueError`` before the env
    steps; the tracker (step, cluster, re-identification window) changes only after the env
    below has accepted the step, so a refused step leaves no trace.

    Args:
        track: ``"sequence"`` or ``"cluster"`` (see above).
        env: an excavator env (flat ``Dict`` observation with ``end_effector``,
            ``bucket_angle``, ``joint_pos``).
        structure: a fitted :class:`~sa_gym.assist.TaskStructure`.
        mode: see above.
        window: samples used for re-identification (>= 1).
        reidentify: ``"pose"`` or ``"segmenter"`` (see above).
        margin: nats per sample a better cluster must win by (>= 0).
        hint_key: the observation key (a collision raises ``ValueError``).
    """

    def __init__(self, env: gym.Env, structure, mode: str = "pose+levers", window: int = 10,
                 reidentify: str = "pose", margin: float = 2.0, hint_key: str = "hint",
                 track: str = "sequence"):
        gym.utils.RecordConstructorArgs.__init__(self, structure=structure, mode=mode, window=window,
                                                 reidentify=reidentify, margin=margin, hint_key=hint_key,
                                                 track=track)
        gym.Wrapper.__init__(self, env)
        if track not in _TRACK:
            raise ValueError(f"track={track!r} is not supported; use one of {_TRACK}")
        if mode not in _MODES:
            raise ValueError(f"mode={mode!r} is not supported; use one of {_MODES}")
        if reidentify not in _REIDENTIFY:
            raise ValueError(f"reidentify={reidentify!r} is not supported; use one of {_REIDENTIFY}")
        if isinstance(window, bool) or int(window) != window or window < 1:
            raise ValueError(f"window={window!r} must be a positive integer (samples)")
        if not (np.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin={margin!r} must be >= 0 (nats per sample)")
        if not hasattr(structure, "clusters_"):
            raise ValueError("structure must be a fitted TaskStructure (TaskStructure.from_segmentation(...))")
        if track == "sequence" and not hasattr(structure, "sequence_clusters_"):
            raise ValueError("track='sequence' needs a TaskStructure with a segment sequence (rebuild it with "
                             "TaskStructure.from_segmentation); or use track='cluster'")
        if reidentify == "segmenter" and getattr(structure, "segmenter", None) is None:
            raise ValueError("reidentify='segmenter' needs structure.segmenter (pass segmenter= to "
                             "TaskStructure.from_segmentation); or use reidentify='pose'")
        base = env.observation_space
        if not isinstance(base, spaces.Dict):
            raise TypeError(f"SubgoalHintWrapper needs a flat Dict observation space, got {type(base).__name__}")
        for key in ("end_effector", "bucket_angle", "joint_pos"):
            if key not in base.spaces:
                raise ValueError(f"observation has no {key!r}: SubgoalHintWrapper needs the excavator observation")
        if hint_key in base.spaces:
            raise ValueError(f"observation key {hint_key!r} already exists; SubgoalHintWrapper would overwrite it "
                             "(pass another hint_key)")
        self.structure = structure
        self.mode = mode
        self.window = int(window)
        self.reidentify = reidentify
        self.margin = float(margin)
        self.hint_key = hint_key
        self.track = track
        self._step = 0
        ee, ba = base.spaces["end_effector"], base.spaces["bucket_angle"]
        lo = np.concatenate([ee.low, ba.low, -np.ones(4), [0.0]]).astype(np.float32)
        hi = np.concatenate([ee.high, ba.high, np.ones(4), [1.0]]).astype(np.float32)
        self._lo, self._hi = lo, hi
        entries = dict(base.spaces)
        entries[hint_key] = spaces.Box(lo, hi, dtype=np.float32)
        self.observation_space = spaces.Dict(entries)
        self._box_actions = isinstance(env.action_space, spaces.Box)
        self._poses: deque = deque(maxlen=self.window)
        self._rows: deque = deque(maxlen=self.window)
        self._last_obs = None
        self._cluster = int(structure.clusters_[0])
        self._card = None

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed=None, options=None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._poses.clear()
        self._rows.clear()
        self._last_obs = obs
        self._step = 0
        if self.track == "cluster":  # only the cluster chain keeps a re-identification window
            self._poses.append(excavator_pose(obs))
            self._cluster = self._best_cluster(None)
        return self._emit(obs, info)

    def step(self, action):
        u = check_action(action, self.action_space, "SubgoalHintWrapper") if self._box_actions else action
        window = self.track == "cluster"  # the re-identification window (the sequence needs none)
        row = None
        if window and self.reidentify == "segmenter" and self._last_obs is not None:
            row = excavator_features(self._last_obs, np.asarray(u, dtype=np.float64), **self.structure.feature_kwargs)
        obs, reward, terminated, truncated, info = self.env.step(action)
        # the tracker changes only once the env has accepted the step
        if row is not None:
            self._rows.append(row)
        if window:
            self._poses.append(excavator_pose(obs))
        self._last_obs = obs
        self._track(obs)
        obs, info = self._emit(obs, info)
        return obs, reward, terminated, truncated, info

    # -- tracking --------------------------------------------------------------------------
    def _scores(self) -> np.ndarray | None:
        st = self.structure
        if self.reidentify == "pose":
            return st.score_poses(np.array(self._poses)).sum(axis=0)
        if not self._rows:
            return None
        X = np.array([r[0] for r in self._rows])
        Y = np.array([r[1] for r in self._rows])
        s = st.segmenter.score_models(X, Y).sum(axis=0)
        return np.array([s[c] if c < s.shape[0] else -np.inf for c in st.clusters_])

    def _best_cluster(self, scores) -> int:
        scores = self._scores() if scores is None else scores
        if scores is None:
            return self._cluster
        return int(self.structure.clusters_[int(np.argmax(scores))])

    def _track(self, obs) -> None:
        st = self.structure
        q = np.asarray(obs["joint_pos"], dtype=np.float64)
        if self.track == "sequence":
            fill = obs.get("bucket_fill")
            self._step = st.sequence_advance(self._step, q, None if fill is None else float(np.asarray(fill).reshape(-1)[0]))
            return
        if st.reached(q, self._cluster):
            self._cluster = st.next_cluster(self._cluster)
            return
        scores = self._scores()
        if scores is None:
            return
        r = int(st.clusters_[int(np.argmax(scores))])
        if r == self._cluster or r in st.predecessors(self._cluster):
            return
        n = len(self._rows) if self.reidentify == "segmenter" else len(self._poses)
        if scores[st.index_of(r)] - scores[st.index_of(self._cluster)] > self.margin * max(n, 1):
            self._cluster = r

    def _emit(self, obs, info):
        st = self.structure
        q = np.asarray(obs["joint_pos"], dtype=np.float64)
        if self.track == "sequence":
            card = st.sequence_card(q, self._step)
        else:
            card = st.flash_card(q, self._cluster)
        self._cluster = card.cluster  # the card advanced if the end pose was reached
        self._card = card
        hint = np.zeros(9, dtype=np.float32)
        if self.mode != "none":
            hint[0:4] = card.target_pose
            hint[8] = card.progress
        if self.mode == "pose+levers":
            hint[4:8] = card.levers
        np.clip(hint, self._lo, self._hi, out=hint)
        out = dict(obs)
        out[self.hint_key] = hint
        info = dict(info)
        info["hint_cluster"] = int(card.cluster)
        info["hint_step"] = int(self._step) if self.track == "sequence" else -1
        info["hint_target_pose"] = card.target_pose.copy()
        info["hint_levers"] = card.levers.copy()
        info["hint_progress"] = float(card.progress)
        return out, info
