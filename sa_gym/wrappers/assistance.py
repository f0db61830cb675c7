"""`AssistanceWrapper`: task-aware shared autonomy on top of any operator (Gao, Kohlhaas &
Zöllner, ICINCO 2016, Sec. 3.4 and 4.3).

The action the wrapper receives is the operator's joystick command ``u_human``. Every step:

1. **recognise** -- :meth:`TaskRecognizer.recognize` over the target points of ALL candidate
   components, taken from ``info["candidates"]`` of the previous step (what the robot
   perceived when the operator chose ``u_human``; never the ground-truth intent), gives the
   component, its cluster probabilities ``p`` (K clusters), the confidence ``max_c p_c`` and
   the normalised entropy ``H(p) / log K``;
2. **autonomous command** -- ``u_auto = E[u | s, p]``, GMR of the command on the recognised
   component's target point ``s`` (:class:`~sa_gym.assist.autonomy.ClusterCommandModel`);
3. **blend** -- ``alpha = arbitration(confidence, entropy)`` and
   ``u = (1 - alpha) u_human + alpha u_auto`` (:mod:`sa_gym.assist.arbitration`);
4. **safety** (optional) -- :class:`~sa_gym.assist.arbitration.LaserSafety` on the laser scan
   of the previous observation;
5. step the environment with ``u``.

With ``alpha = 0`` and no safety layer the action is passed to the environment untouched, so
the rollout equals the unwrapped one (the recogniser draws no random numbers).

Observation: the wrapped (flat) ``Dict`` plus ``obs[obs_key]``, ONE ``Box`` of ``K + 7``
float32 entries (layout :attr:`AssistanceWrapper.assist_slices`, split by
:meth:`AssistanceWrapper.unpack`): ``proba`` (K cluster probabilities of the recognised
component), ``target`` (its target point, m, robot frame, clipped to ``target_range``),
``confidence``, ``entropy``, ``u_auto`` (3). It describes the recognition of the command just
executed; after ``reset`` (nothing recognised yet) ``proba`` is uniform, ``entropy`` 1,
``confidence`` 1/K and the rest 0. A ``Box`` observation becomes ``{"observation": box, ...}``.

``info`` (recorded by :class:`~sa_gym.wrappers.DemonstrationRecorder`): ``u_human`` (the
command received), ``u_auto``, ``u_assist`` (what this wrapper sent down), ``u_exec`` (what
the env applied as reported below it -- the sa_gym envs report the command after their
clipping -- else ``u_assist``), ``alpha``,
``cluster`` (label), ``component`` (id), ``component_index``, ``entropy``, ``confidence``,
``needs_demonstration`` and ``uncertain_steps``.

Unknown patterns (the paper's future work, "actively query for an update of the
demonstration data"): ``info["needs_demonstration"]`` is True while the normalised entropy
has stayed above ``demo_entropy`` for at least ``demo_steps`` consecutive steps (steps on which
the operator gives (almost) no command, ``max|u_human| < min_command``, carry no evidence and
neither extend nor break the streak). Then record demonstrations of the pattern and call
``recognizer.partial_fit(task_features(demos).X)``: the wrapper holds the same recogniser
object and uses what it learnt from the next step on (after a ``refit`` that renumbers the
clusters, a command model built from the recogniser is rebuilt; a changed number of clusters
raises, because the observation space was built for K).

A received action that is not an array of 3 real numbers (bool, complex, string) or holds
NaN or inf raises ``TypeError`` / ``ValueError`` before anything is recognised or counted;
the wrapper's state (held recognition, step count, uncertainty streak) changes only after the
env below has stepped, so a refused step leaves no trace.

Novelty (``novelty=True``; the recogniser needs :meth:`TaskRecognizer.fit_novelty`): every
recognition also scores the chosen component's feature with the recogniser's novelty score
(:meth:`TaskRecognizer.novelty_scores`); a step whose score is above the alarm threshold is
*novel*. Then ``needs_demonstration`` counts consecutive novel steps instead of high-entropy
ones (same ``demo_steps`` and ``min_command`` rules), and the assistance is held back: on a
novel step ``alpha = 0`` whatever the policy says (the operator's command goes through as with
``alpha = 0``). ``info`` gains ``novelty`` (the score), ``novel`` (bool), ``novelty_threshold``
and ``alpha_policy`` (the policy's alpha before the hold). With ``novelty_obs=True`` the assist
vector gains a last entry ``novel`` (0 or 1); the default keeps the space above.

Where to put it: the assistance runs on the robot, so a teleoperation channel goes OUTSIDE it
(``CommandLatency(AssistanceWrapper(env, ...))``: the delayed operator command meets fresh
sensor data), and a recorder outside both (its action is then the operator's command).
"""

from __future__ import annotations

import numbers
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from sklearn.utils.validation import check_is_fitted

from sa_gym.assist.arbitration import LaserSafety, make_policy
from sa_gym.assist.autonomy import ClusterCommandModel
from sa_gym.envs._contract import check_action
from sa_gym.features import TASK_FEATURE_NAMES

__all__ = ["AssistanceWrapper"]

_N_FEATURES = len(TASK_FEATURE_NAMES)


class AssistanceWrapper(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Blend the operator's command with the autonomous command of the recognised task
    (module docstring).

    Args:
        env: an environment that reports ``info[candidates_key]`` (``points`` (M, 2) in the
            robot frame, ``ids``, ``distances``), e.g. ``sa_gym/IndoorTeleop-v0``, with a
            ``Box`` action space of shape (3,).
        recognizer: a fitted :class:`~sa_gym.assist.TaskRecognizer` (6 task features).
        arbitration: a policy name of :data:`~sa_gym.assist.arbitration.ARBITRATION_POLICIES`
            (``"none"``, ``"fixed"``, ``"confidence"``, ``"entropy_gated"``; defaults of the
            class) or a policy object ``(confidence, entropy) -> alpha``.
        safety: None (off), True (``LaserSafety`` with the env's speed limit) or a
            :class:`~sa_gym.assist.arbitration.LaserSafety`; needs ``obs["laser"]`` and
            ``env.unwrapped.beam_angles``.
        autonomy: a fitted :class:`~sa_gym.assist.autonomy.ClusterCommandModel` over the
            recogniser's clusters; None builds ``ClusterCommandModel.from_recognizer``.
        obs_key: the observation key added.
        target_range: clip of the target point in the observation (m).
        demo_entropy: normalised entropy above which a step counts as uncertain.
        demo_steps: consecutive uncertain steps that raise ``needs_demonstration``.
        min_command: below this ``max|u_human|`` a step carries no evidence (see above).
        recognize_every: recognise every this many steps (1 = every step, the paper's online
            recognition); in between the component and cluster probabilities are held and
            only ``u_auto`` is recomputed at the component's fresh target point (cheaper).
        max_candidates: recognise over the nearest this many candidates only (None: all).
        candidates_key: the ``info`` key of the candidate components.
        novelty: use the recogniser's novelty alarm for ``needs_demonstration`` and hold the
            assistance back (alpha = 0) on novel steps (module docstring); needs
            ``recognizer.fit_novelty(...)``.
        novelty_obs: add the ``novel`` flag to ``obs[obs_key]`` (needs ``novelty=True``).

    The constructor arguments are recorded for the env spec (``RecordConstructorArgs``:
    gymnasium deep-copies them, the recogniser included, so a spec can rebuild the wrapper).
    """

    def __init__(self, env: gym.Env, recognizer, arbitration: Any = "confidence", safety: Any = None, *,
                 autonomy: ClusterCommandModel | None = None, obs_key: str = "assist",
                 target_range: float = 20.0, demo_entropy: float = 0.7, demo_steps: int = 20,
                 min_command: float = 0.05, recognize_every: int = 1, max_candidates: int | None = None,
                 candidates_key: str = "candidates", novelty: bool = False, novelty_obs: bool = False):
        gym.utils.RecordConstructorArgs.__init__(
            self, recognizer=recognizer, arbitration=arbitration, safety=safety, autonomy=autonomy,
            obs_key=obs_key, target_range=target_range, demo_entropy=demo_entropy, demo_steps=demo_steps,
            min_command=min_command, recognize_every=recognize_every, max_candidates=max_candidates,
            candidates_key=candidates_key, novelty=novelty, novelty_obs=novelty_obs)
        gym.Wrapper.__init__(self, env)
        # --- the recogniser
        if not hasattr(recognizer, "recognize"):
            raise TypeError(f"recognizer must be a fitted TaskRecognizer, got {type(recognizer).__name__}.")
        check_is_fitted(recognizer, "classifier_", msg="AssistanceWrapper needs a fitted TaskRecognizer; call "
                        "recognizer.fit(task_features(demos).X) first.")
        width = getattr(recognizer, "n_features_in_", None)
        clf_width = getattr(recognizer.classifier_, "n_features_in_", width)
        if width != _N_FEATURES or clf_width != _N_FEATURES:
            bad = clf_width if width == _N_FEATURES else width
            raise ValueError(f"recognizer was fitted on features of width {bad}; "
                             f"AssistanceWrapper needs the {_N_FEATURES} task features {TASK_FEATURE_NAMES}: fit "
                             "it on sa_gym.features.task_features(demos).X.")
        self.recognizer = recognizer
        self._own_autonomy = autonomy is None
        self.autonomy = ClusterCommandModel.from_recognizer(recognizer) if autonomy is None else autonomy
        self._check_autonomy()
        self.n_clusters = int(recognizer.n_clusters_)
        self._refits = getattr(recognizer, "n_refits_", 0)
        # --- policy and safety
        self.arbitration = make_policy(arbitration)
        base = env.unwrapped
        if isinstance(env.observation_space, spaces.Dict):
            entries = dict(env.observation_space.spaces)
            self._wrap_box = False
        elif isinstance(env.observation_space, spaces.Box):
            entries = {"observation": env.observation_space}
            self._wrap_box = True
        else:
            raise TypeError(f"AssistanceWrapper needs a Dict or Box observation space, got "
                            f"{type(env.observation_space).__name__}.")
        if not (isinstance(env.action_space, spaces.Box) and env.action_space.shape == (3,)):
            raise TypeError(f"AssistanceWrapper needs a Box action space of shape (3,) (v_x, v_y, v_omega), got "
                            f"{env.action_space}.")
        if safety is True:
            safety = LaserSafety(max_linear_speed=float(getattr(base, "max_linear_speed", 0.5)))
        elif safety is False:
            safety = None
        if safety is not None:
            if not isinstance(safety, LaserSafety):
                raise TypeError(f"safety={safety!r} must be None, True or a LaserSafety.")
            angles = getattr(base, "beam_angles", None)
            laser = entries.get("laser")
            if angles is None or laser is None or tuple(laser.shape) != np.shape(angles):
                raise ValueError("safety needs obs['laser'] and env.unwrapped.beam_angles of the same length "
                                 f"(got laser {None if laser is None else laser.shape}, beam_angles "
                                 f"{None if angles is None else np.shape(angles)}); use safety=None for this env.")
            speed = getattr(base, "max_linear_speed", None)
            if speed is not None and not np.isclose(float(speed), safety.max_linear_speed):
                raise ValueError(f"safety.max_linear_speed={safety.max_linear_speed!r} differs from the env's "
                                 f"max_linear_speed={speed!r}; use LaserSafety(max_linear_speed={speed!r}) or "
                                 "safety=True.")
            self._beam_angles = np.asarray(angles, dtype=np.float64).copy()
        self.safety = safety
        # --- the env must report candidates
        if not callable(getattr(base, candidates_key, None)):
            raise ValueError(f"AssistanceWrapper recognises the task over info[{candidates_key!r}] (the candidate "
                             f"components' target points), which {type(base).__name__} does not report (it has no "
                             f"'{candidates_key}' method); use an sa_gym indoor env such as "
                             "gym.make('sa_gym/IndoorTeleop-v0').")
        self.candidates_key = candidates_key
        # --- parameters
        if not isinstance(obs_key, str) or not obs_key:
            raise TypeError(f"obs_key={obs_key!r} must be a non-empty string.")
        if obs_key in entries:
            raise ValueError(f"observation key {obs_key!r} already exists; AssistanceWrapper would overwrite it "
                             "(pass another obs_key).")
        for name, v in (("target_range", target_range),):
            if isinstance(v, bool) or not isinstance(v, numbers.Real) or not v > 0:
                raise ValueError(f"{name}={v!r} must be a positive number (m).")
        if isinstance(demo_entropy, bool) or not isinstance(demo_entropy, numbers.Real) or not 0 <= demo_entropy <= 1:
            raise ValueError(f"demo_entropy={demo_entropy!r} must be a normalised entropy in [0, 1].")
        if not isinstance(min_command, numbers.Real) or not 0 <= min_command <= 1:
            raise ValueError(f"min_command={min_command!r} must be in [0, 1] (stick units).")
        for name, v in (("demo_steps", demo_steps), ("recognize_every", recognize_every)):
            if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < 1:
                raise ValueError(f"{name}={v!r} must be a positive integer (steps).")
        if max_candidates is not None and (isinstance(max_candidates, bool) or not isinstance(
                max_candidates, numbers.Integral) or max_candidates < 1):
            raise ValueError(f"max_candidates={max_candidates!r} must be None or a positive integer.")
        self.obs_key = obs_key
        self.target_range = float(target_range)
        self.demo_entropy = float(demo_entropy)
        self.demo_steps = int(demo_steps)
        self.min_command = float(min_command)
        self.recognize_every = int(recognize_every)
        self.max_candidates = None if max_candidates is None else int(max_candidates)
        for name, v in (("novelty", novelty), ("novelty_obs", novelty_obs)):
            if not isinstance(v, (bool, np.bool_)):
                raise TypeError(f"{name}={v!r} must be True or False.")
        if novelty_obs and not novelty:
            raise ValueError("novelty_obs=True needs novelty=True (the flag comes from the novelty alarm).")
        if novelty and getattr(recognizer, "novelty_alarm_threshold_", None) is None:
            raise ValueError("novelty=True needs a novelty alarm: call recognizer.fit_novelty(X_tuning, "
                             "false_alarm=0.05) with task features of held-out known-task demonstrations first.")
        self.novelty = bool(novelty)
        self.novelty_obs = bool(novelty_obs)
        # --- the observation space
        K = self.n_clusters
        layout = (("proba", K, 0.0, 1.0), ("target", 2, -self.target_range, self.target_range),
                  ("confidence", 1, 0.0, 1.0), ("entropy", 1, 0.0, 1.0), ("u_auto", 3, -1.0, 1.0))
        if self.novelty_obs:
            layout += (("novel", 1, 0.0, 1.0),)
        self.assist_slices: dict[str, slice] = {}
        lo, hi, i = [], [], 0
        for name, n, a, b in layout:
            self.assist_slices[name] = slice(i, i + n)
            lo += [a] * n
            hi += [b] * n
            i += n
        self._low, self._high = np.asarray(lo, np.float32), np.asarray(hi, np.float32)
        entries[obs_key] = spaces.Box(self._low, self._high, dtype=np.float32)
        self.observation_space = spaces.Dict(entries)
        self._reset_state()

    # ------------------------------------------------------------------ helpers
    def _check_autonomy(self):
        a, r = self.autonomy, self.recognizer
        check_is_fitted(a, "gmr_", msg="autonomy must be a fitted ClusterCommandModel (or None).")
        if not np.array_equal(np.asarray(a.classes_), np.asarray(r.classes_)):
            raise ValueError(f"autonomy's clusters {np.asarray(a.classes_).tolist()} differ from the recogniser's "
                             f"{np.asarray(r.classes_).tolist()}; build it with "
                             "ClusterCommandModel.from_recognizer(recognizer).")

    def _reset_state(self):
        K = self.n_clusters
        self._points: np.ndarray | None = None
        self._ids: tuple = ()
        self._distances: np.ndarray | None = None
        self._laser: np.ndarray | None = None
        self._t = 0
        self._held: tuple | None = None  # (component, cluster, proba, confidence, entropy, novelty)
        self.uncertain_steps = 0
        vec = np.zeros(self._low.shape, np.float32)
        vec[self.assist_slices["proba"]] = 1.0 / K
        vec[self.assist_slices["confidence"]] = 1.0 / K
        vec[self.assist_slices["entropy"]] = 1.0
        self._assist = vec

    def _perceive(self, obs, info) -> None:
        cand = info.get(self.candidates_key)
        if cand is None or "points" not in cand:
            raise ValueError(f"the env returned no info[{self.candidates_key!r}]['points']; AssistanceWrapper needs "
                             "the candidate components' target points every step.")
        self._points = np.asarray(cand["points"], dtype=np.float64)
        self._ids = tuple(cand.get("ids", range(self._points.shape[0])))
        d = cand.get("distances")
        self._distances = np.hypot(self._points[:, 0], self._points[:, 1]) if d is None else np.asarray(d, float)
        if self.safety is not None:
            self._laser = np.asarray(obs["laser"], dtype=np.float64)

    def _sync_recognizer(self) -> None:
        refits = getattr(self.recognizer, "n_refits_", 0)
        if refits == self._refits:
            return
        if int(self.recognizer.n_clusters_) != self.n_clusters:
            raise RuntimeError(f"the recogniser was refitted and now has {self.recognizer.n_clusters_} clusters; this "
                               f"wrapper's observation space was built for {self.n_clusters}: wrap the env anew.")
        if self._own_autonomy:
            self.autonomy = ClusterCommandModel.from_recognizer(self.recognizer)
        self._check_autonomy()
        self._refits = refits

    def _recognize(self, u: np.ndarray) -> tuple:
        pts = self._points
        idx = None
        if self.max_candidates is not None and pts.shape[0] > self.max_candidates:
            idx = np.argsort(self._distances, kind="stable")[: self.max_candidates]
            pts = pts[idx]
        rec = self.recognizer.recognize(pts, u)
        comp = rec.component_index if idx is None else int(idx[rec.component_index])
        proba = np.asarray(rec.cluster_probabilities, dtype=np.float64)
        nov = None
        if self.novelty:
            nov = float(self.recognizer.novelty_scores(rec.features[rec.component_index][None])[0])
        return comp, rec.cluster, proba, float(proba.max()), float(rec.normalized_entropy), nov

    @staticmethod
    def _label(c):
        return c.item() if isinstance(c, np.generic) else c

    def unpack(self, assist_vector) -> dict[str, np.ndarray]:
        """Split an ``obs[obs_key]`` vector into its named parts (:attr:`assist_slices`)."""
        v = np.asarray(assist_vector)
        if v.shape != self._low.shape:
            raise ValueError(f"assist_vector must have shape {self._low.shape}, got {v.shape}.")
        return {k: v[s] for k, s in self.assist_slices.items()}

    def _observation(self, obs):
        out = {"observation": obs} if self._wrap_box else dict(obs)
        out[self.obs_key] = self._assist.copy()
        return out

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        self._reset_state()
        self._perceive(obs, info)
        return self._observation(obs), info

    def step(self, action):
        plan = self._plan(action)
        obs, reward, terminated, truncated, info = self.env.step(plan[-2])
        return self._after(plan, obs, reward, terminated, truncated, info)

    def _needs_recognition(self) -> bool:
        return self._held is None or self._t % self.recognize_every == 0

    def _plan(self, action, held: tuple | None = None, u_auto: np.ndarray | None = None) -> tuple:
        """Everything before the env steps: check, recognise (unless ``held`` is given: a
        recognition made elsewhere, e.g. batched over many envs), the autonomous command
        (unless ``u_auto`` is given, likewise), blend, safety. Returns
        ``(u_h, u_c, held, target, u_auto, alpha, alpha_policy, novel, u_send, u_sent)``;
        changes no state (:meth:`_after` does, once the env accepted the step)."""
        if self._points is None:
            raise RuntimeError("call reset() before step()")
        u_h = check_action(action, self.action_space, "AssistanceWrapper")
        u_c = np.minimum(np.maximum(u_h, -1.0), 1.0)  # np.clip's values (no bound at zero), less overhead
        self._sync_recognizer()
        if held is None:
            held = self._held
            if self._needs_recognition():
                held = self._recognize(u_c)
        comp, cluster, proba, conf, ent, nov = held
        target = self._points[comp]
        if u_auto is None:
            u_auto = self.autonomy.predict(target, cluster_proba=proba)
        alpha = float(self.arbitration(conf, ent))
        if not 0.0 <= alpha <= 1.0:
            raise ValueError(f"the arbitration policy {self.arbitration!r} returned alpha={alpha!r}; it must be "
                             "in [0, 1].")
        alpha_policy = alpha
        novel = bool(self.novelty and nov > self.recognizer.novelty_alarm_threshold_)
        if novel:
            alpha = 0.0  # the pattern is unknown: hold the assistance back
        if alpha == 0.0 and self.safety is None:
            u_send = action  # untouched: the rollout equals the unwrapped one
            u_sent = u_h.copy()
        else:
            u_sent = (1.0 - alpha) * u_c + alpha * u_auto
            if self.safety is not None:
                u_sent = self.safety(u_sent, self._laser, self._beam_angles)
            u_send = u_sent
        return u_h, u_c, held, target, u_auto, alpha, alpha_policy, novel, u_send, u_sent

    def _after(self, plan: tuple, obs, reward, terminated, truncated, info):
        """Everything after the env accepted the step planned by :meth:`_plan`."""
        u_h, u_c, held, target, u_auto, alpha, alpha_policy, novel, _, u_sent = plan
        comp, cluster, proba, conf, ent, nov = held
        # the state changes only once the env has accepted the step
        self._held = held
        self._t += 1
        if float(np.max(np.abs(u_c))) >= self.min_command:
            uncertain = novel if self.novelty else ent > self.demo_entropy
            self.uncertain_steps = self.uncertain_steps + 1 if uncertain else 0
        self._perceive(obs, info)
        vec = self._assist
        s = self.assist_slices
        vec[s["proba"]] = np.clip(proba, 0.0, 1.0)  # keeps a -0.0 (np.maximum(-0.0, 0.0) may give 0.0)
        vec[s["target"]] = np.minimum(np.maximum(target, -self.target_range), self.target_range)
        vec[s["confidence"]] = min(max(conf, 0.0), 1.0)
        vec[s["entropy"]] = min(max(ent, 0.0), 1.0)
        vec[s["u_auto"]] = u_auto
        if self.novelty_obs:
            vec[s["novel"]] = float(novel)
        info["u_human"] = u_h.copy()
        info["u_auto"] = np.asarray(u_auto, dtype=np.float64).copy()
        info["u_assist"] = np.asarray(u_sent, dtype=np.float64).copy()
        info.setdefault("u_exec", info["u_assist"].copy())
        info["alpha"] = alpha
        info["cluster"] = self._label(cluster)
        info["component"] = str(self._ids[comp]) if comp < len(self._ids) else str(comp)
        info["component_index"] = int(comp)
        info["entropy"] = ent
        info["confidence"] = conf
        info["uncertain_steps"] = int(self.uncertain_steps)
        info["needs_demonstration"] = bool(self.uncertain_steps >= self.demo_steps)
        if self.novelty:
            info["novelty"] = nov
            info["novel"] = novel
            info["novelty_threshold"] = float(self.recognizer.novelty_alarm_threshold_)
            info["alpha_policy"] = alpha_policy
        return self._observation(obs), reward, terminated, truncated, info

    @property
    def needs_demonstration(self) -> bool:
        """True while the entropy has stayed above ``demo_entropy`` (with ``novelty=True``: the
        novelty score above the recogniser's alarm threshold) for ``demo_steps`` steps."""
        return self.uncertain_steps >= self.demo_steps
