"""Learned operators: a trained stable-baselines3 policy, or behaviour cloning from demonstrations.

* :class:`PolicyOperator` wraps any saved SB3 model (or a loaded one, or anything with SB3's
  ``predict``) as an operator. The algorithm class is taken from ``algorithm`` (a class or a
  name such as ``"PPO"``) or inferred from the saved file's ``data`` member (the policy class's
  module: ``stable_baselines3.sac.policies`` -> SAC, ...; the on-policy actor-critic policies
  are PPO when the file has ``clip_range``, else A2C).
* :class:`BehaviourCloningOperator` is a scikit-learn regressor from a feature vector of what
  the person sees and knows -- the target point of its intent (robot frame), a laser summary
  (minimum range per sector) and the robot's velocity, optionally the task type -- to the
  joystick command, fitted on recorded (observation, command) pairs (Pomerleau 1991, behaviour
  cloning as supervised regression). It is both an estimator (``fit``/``predict``, the
  scikit-learn contract) and an operator (``reset``/``act``).
"""

from __future__ import annotations

import json
import zipfile
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import scipy.sparse
from sklearn.base import BaseEstimator, RegressorMixin, clone
from sklearn.neighbors import KNeighborsRegressor
from sklearn.neural_network import MLPRegressor
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.utils.validation import check_array, check_is_fitted, check_X_y, validate_data

from sa_gym.envs.indoor.tasks import TASK_CODES
from sa_gym.operators.profile import HumanChannel, HumanProfile


# ----------------------------------------------------------------------------------------
# SB3 policy
_SB3_ALGOS = ("A2C", "DDPG", "DQN", "PPO", "SAC", "TD3")


def _algorithm_class(algorithm) -> type:
    if isinstance(algorithm, type):
        return algorithm
    if not isinstance(algorithm, str):
        raise TypeError(f"algorithm={algorithm!r} must be an SB3 algorithm class, its name or None")
    name = algorithm.strip()
    import stable_baselines3

    if hasattr(stable_baselines3, name.upper()) and name.upper() in _SB3_ALGOS:
        return getattr(stable_baselines3, name.upper())
    try:  # optional: sb3-contrib algorithms (TQC, QRDQN, TRPO, RecurrentPPO, ...)
        import sb3_contrib

        for attr in dir(sb3_contrib):
            if attr.lower() == name.lower():
                return getattr(sb3_contrib, attr)
    except ImportError:
        pass
    raise ValueError(f"algorithm={algorithm!r} is not a stable-baselines3 algorithm; use one of "
                     f"{list(_SB3_ALGOS)} (or an sb3-contrib name with sb3-contrib installed), or pass the class")


def infer_algorithm(path: str | Path) -> str:
    """The SB3 algorithm name of a saved model ``.zip``, read from its ``data`` member."""
    p = Path(path)
    if not p.exists() and p.with_suffix(".zip").exists():
        p = p.with_suffix(".zip")
    try:
        with zipfile.ZipFile(p) as zf:
            data = json.loads(zf.read("data"))
    except FileNotFoundError:
        raise FileNotFoundError(f"no saved model at {str(path)!r}") from None
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError) as exc:
        raise ValueError(f"{str(path)!r} is not a stable-baselines3 model archive ({exc}); "
                         f"pass algorithm=... with a model saved by model.save()") from None
    module = str(data.get("policy_class", {}).get("__module__", ""))
    parts = module.split(".")
    if len(parts) >= 3 and parts[1] != "common":
        algo = parts[1]
        return {"qrdqn": "QRDQN", "recurrent": "RecurrentPPO"}.get(algo, algo.upper())
    if "recurrent" in module:
        return "RecurrentPPO"
    if "maskable" in module:
        return "MaskablePPO"
    if "clip_range" in data:
        return "PPO"
    if "cg_max_steps" in data:
        return "TRPO"
    if "normalize_advantage" in data or "rms_prop_eps" in data or "gae_lambda" in data:
        return "A2C"
    raise ValueError(f"cannot infer the algorithm of {str(path)!r} (policy module {module!r}); pass algorithm=...")


class PolicyOperator:
    """A stable-baselines3 policy as an operator.

    Args:
        model_or_path: a loaded SB3 model (or any object with SB3's ``predict``), or the path of
            a model saved with ``model.save``.
        deterministic: take the policy's mode (default) or sample from it.
        algorithm: the algorithm class or name for loading; ``None`` infers it from the file.
        observation_fn: ``f(obs, info) -> policy input``; default: the observation as is (use it
            to add what the policy was trained with, e.g. the intent of ``IntentObservation``).
        device: torch device for loading (``"cpu"``).
        custom_objects: passed to ``load`` (e.g. to replace learning-rate schedules).

    Sampling (``deterministic=False``) draws torch's random numbers inside a forked RNG seeded
    from the operator's own generator, so ``reset(seed)`` makes it reproducible and the global
    torch RNG is untouched. Recurrent policies get their state and ``episode_start`` handled.
    """

    def __init__(self, model_or_path, deterministic: bool = True, algorithm=None,
                 observation_fn: Callable[[Any, dict], Any] | None = None, device: str = "cpu",
                 custom_objects: dict | None = None, seed: int | None = None):
        if isinstance(model_or_path, (str, Path)):
            name = algorithm if algorithm is not None else infer_algorithm(model_or_path)
            cls = _algorithm_class(name)
            self.model = cls.load(str(model_or_path), device=device, custom_objects=custom_objects)
            self.source = str(model_or_path)
        elif hasattr(model_or_path, "predict"):
            self.model = model_or_path
            self.source = type(model_or_path).__name__
        else:
            raise TypeError(f"model_or_path={model_or_path!r} must be a saved model path or an object with "
                            f"predict(obs, state, episode_start, deterministic) such as a stable-baselines3 model")
        self.algorithm = type(self.model).__name__
        self.deterministic = bool(deterministic)
        self.observation_fn = observation_fn
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self._state = None
        self._start = True

    def reset(self, seed: int | None = None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        self._state = None
        self._start = True

    def act(self, obs: Any, info: dict) -> np.ndarray:
        x = self.observation_fn(obs, info) if self.observation_fn is not None else obs
        kwargs = {"state": self._state, "episode_start": np.array([self._start]), "deterministic": self.deterministic}
        if self.deterministic:
            action, self._state = self.model.predict(x, **kwargs)
        else:
            import torch

            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(int(self.rng.integers(2**31 - 1)))
                action, self._state = self.model.predict(x, **kwargs)
        self._start = False
        return np.asarray(action, dtype=np.float32).reshape(-1) if np.ndim(action) else np.asarray(action)

    def __repr__(self) -> str:
        return f"PolicyOperator({self.source!r}, algorithm={self.algorithm}, deterministic={self.deterministic})"


# ----------------------------------------------------------------------------------------
# behaviour cloning
def laser_summary(laser: np.ndarray, sectors: int = 8, clip: float = 3.0) -> np.ndarray:
    """Minimum range per angular sector, clipped to ``clip`` m: ``(..., beams)`` -> ``(..., sectors)``.

    Beams are split into ``sectors`` equal consecutive groups (for the indoor laser the first
    sector starts behind the robot, at -pi).
    """
    laser = np.asarray(laser, dtype=float)
    n = laser.shape[-1]
    if not 1 <= sectors <= n:
        raise ValueError(f"laser_sectors={sectors!r} must be between 1 and the number of beams ({n})")
    edges = np.linspace(0, n, sectors + 1).round().astype(int)
    out = np.stack([laser[..., a:b].min(axis=-1) for a, b in zip(edges[:-1], edges[1:])], axis=-1)
    return np.minimum(out, clip)


def indoor_features(laser, velocity, target_point, task=None, *, laser_sectors: int = 8,
                    laser_clip: float = 3.0) -> np.ndarray:
    """The behaviour-cloning feature vector, ``(N, d)``.

    Columns: target point ``(x, y)`` in the robot frame, its distance and bearing as
    ``(cos, sin)``, the laser summary (:func:`laser_summary`), the velocity ``(v_x, v_y,
    v_omega)`` and, when ``task`` (codes, ``(N,)``) is given, a one-hot of the seven task types.
    """
    tp = np.atleast_2d(np.asarray(target_point, dtype=float))
    vel = np.atleast_2d(np.asarray(velocity, dtype=float))
    las = np.atleast_2d(np.asarray(laser, dtype=float))
    n = tp.shape[0]
    if tp.shape[1] != 2:
        raise ValueError(f"target_point must have shape (N, 2), got {tp.shape}")
    if vel.shape != (n, 3) or las.shape[0] != n:
        raise ValueError(f"laser {las.shape}, velocity {vel.shape} and target_point {tp.shape} must share N rows "
                         f"(velocity (N, 3))")
    dist = np.hypot(tp[:, 0], tp[:, 1])
    bearing = np.arctan2(tp[:, 1], tp[:, 0])
    cols = [tp, dist[:, None], np.cos(bearing)[:, None], np.sin(bearing)[:, None],
            laser_summary(las, laser_sectors, laser_clip), vel]
    if task is not None:
        codes = np.asarray(task).reshape(-1)
        if codes.shape[0] != n:
            raise ValueError(f"task has {codes.shape[0]} entries for {n} rows")
        unknown = set(map(str, codes)) - set(TASK_CODES)
        if unknown:
            raise ValueError(f"task codes {sorted(unknown)} are unknown; use {list(TASK_CODES)}")
        cols.append((codes.astype(str)[:, None] == np.array(TASK_CODES)[None, :]).astype(float))
    return np.hstack(cols)


_REGRESSORS = ("knn", "mlp")


def _is_obs_dict(X) -> bool:
    """A dict of observation arrays (a scipy ``dok`` sparse matrix is a dict too: not one)."""
    return isinstance(X, Mapping) and not scipy.sparse.issparse(X)


class BehaviourCloningOperator(RegressorMixin, BaseEstimator):
    """A simulated human cloned from demonstrations: features -> joystick command.

    Args:
        regressor: ``"knn"`` (:class:`~sklearn.neighbors.KNeighborsRegressor`, distance
            weighted), ``"mlp"`` (:class:`~sklearn.neural_network.MLPRegressor`) or any
            scikit-learn regressor (cloned). Features are standardised first.
        n_neighbors: k of the KNN regressor.
        hidden_layer_sizes, max_iter: of the MLP regressor.
        laser_sectors, laser_clip: the laser summary (:func:`laser_summary`).
        use_task: add the task type one-hot when the training data has ``task``.
        profile: a :class:`HumanProfile` (or preset name) whose channel is applied to the
            predicted command in :meth:`act`; ``None`` (default) uses the prediction as is
            (the demonstrations already carry the person's habits).
        random_state: seeds the MLP and the channel.

    ``fit(X, y)``: the observations ``X`` are either a dict of arrays with
    ``laser`` (N, beams), ``velocity`` (N, 3) and ``target_point`` (N, 2) -- plus ``task``
    (N,) codes -- (keyword arguments ``target_points``/``tasks`` supply or override those two)
    or a ready feature matrix (N, d); the commands ``y`` are (N, 3) (or (N,) for one output).
    In :meth:`act` the target point and task come from ``info["intent"]``.
    """

    def __init__(self, regressor="knn", n_neighbors: int = 5, hidden_layer_sizes=(64, 64), max_iter: int = 500,
                 laser_sectors: int = 8, laser_clip: float = 3.0, use_task: bool = True,
                 profile: str | HumanProfile | None = None, random_state: int | None = None):
        self.regressor = regressor
        self.n_neighbors = n_neighbors
        self.hidden_layer_sizes = hidden_layer_sizes
        self.max_iter = max_iter
        self.laser_sectors = laser_sectors
        self.laser_clip = laser_clip
        self.use_task = use_task
        self.profile = profile
        self.random_state = random_state

    # --------------------------------------------------------------------------------
    def _make_regressor(self):
        r = self.regressor
        if isinstance(r, str):
            if r == "knn":
                if not (isinstance(self.n_neighbors, (int, np.integer)) and self.n_neighbors >= 1):
                    raise ValueError(f"n_neighbors={self.n_neighbors!r} must be a positive integer")
                return KNeighborsRegressor(n_neighbors=int(self.n_neighbors), weights="distance", algorithm="kd_tree")
            if r == "mlp":
                return MLPRegressor(hidden_layer_sizes=tuple(self.hidden_layer_sizes), max_iter=int(self.max_iter),
                                    early_stopping=False, random_state=self.random_state)
            raise ValueError(f"regressor={r!r} is unknown; use one of {list(_REGRESSORS)} or a scikit-learn regressor")
        if hasattr(r, "fit") and hasattr(r, "predict"):
            return clone(r)
        raise TypeError(f"regressor={r!r} must be 'knn', 'mlp' or a scikit-learn regressor with fit/predict")

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.multi_output = True
        tags.target_tags.single_output = True
        return tags

    def _dict_features(self, observations: Mapping, target_points, tasks, *, fitting: bool) -> np.ndarray:
        missing = [k for k in ("laser", "velocity") if k not in observations]
        tp = target_points if target_points is not None else observations.get("target_point")
        if tp is None:
            missing.append("target_point (or target_points=...)")
        if missing:
            raise ValueError(f"observations is missing {missing}; give a dict with laser, velocity and "
                             f"target_point arrays, or a feature matrix")
        task = tasks if tasks is not None else observations.get("task")
        if fitting:
            self.uses_task_ = bool(self.use_task and task is not None)
        elif self.uses_task_ and task is None:
            raise ValueError("the model was fitted with task codes; pass tasks=... (or observations['task'])")
        return indoor_features(observations["laser"], observations["velocity"], tp,
                               task if self.uses_task_ else None,
                               laser_sectors=self.laser_sectors, laser_clip=self.laser_clip)

    def fit(self, X, y, target_points=None, tasks=None) -> "BehaviourCloningOperator":
        """Fit on (observation, command) pairs; returns ``self``.

        ``X``: the observations -- a dict of arrays (``laser``, ``velocity``, ``target_point``,
        optional ``task``) or a feature matrix ``(N, d)``; ``y``: the commands ``(N, 3)``.
        """
        if _is_obs_dict(X):
            x = self._dict_features(X, target_points, tasks, fitting=True)
            x, y = check_X_y(x, y, multi_output=True, y_numeric=True)
            self.input_ = "observations"
            self.n_features_in_ = x.shape[1]
        else:
            x, y = validate_data(self, X, y, multi_output=True, y_numeric=True)
            self.uses_task_ = False
            self.input_ = "features"
        model = self._make_regressor()
        if isinstance(model, KNeighborsRegressor) and model.n_neighbors > x.shape[0]:
            model.set_params(n_neighbors=x.shape[0])
        self.model_ = make_pipeline(StandardScaler(), model).fit(x, y)
        self.n_iter_ = int(getattr(self.model_[-1], "n_iter_", 1))
        self.n_outputs_ = 1 if np.ndim(y) == 1 else int(np.shape(y)[1])
        self.reset(self.random_state)
        return self

    def fit_dataset(self, dataset, *, uses_intent: bool = True) -> "BehaviourCloningOperator":
        """Fit on recorded episodes (a ``DemoDataset`` or a list of episodes).

        Uses each episode's observations (the first N of N+1), its operator commands
        (``actions``) and the target point and task of the person's own intent (the
        episode's ``ground_truth``: a cloned *human* knows what it intends; learning code
        that infers intent must not do this).
        """
        if not uses_intent:
            raise ValueError("uses_intent=False: the cloned operator needs its intent's target point")
        obs_parts: dict[str, list] = {"laser": [], "velocity": [], "target_point": [], "task": []}
        cmds = []
        for ep in dataset:
            n = len(ep.actions)
            obs_parts["laser"].append(np.asarray(ep.observations["laser"])[:n])
            obs_parts["velocity"].append(np.asarray(ep.observations["velocity"])[:n])
            obs_parts["target_point"].append(np.asarray(ep.ground_truth["target_point"])[:n])
            obs_parts["task"].append(np.asarray(ep.ground_truth["task"]).astype(str)[:n])
            cmds.append(np.asarray(ep.actions)[:n])
        if not cmds:
            raise ValueError("dataset has no episodes to fit on")
        obs = {k: np.concatenate(v) for k, v in obs_parts.items()}
        return self.fit(obs, np.concatenate(cmds))

    def predict(self, X, target_points=None, tasks=None) -> np.ndarray:
        """Commands for a batch of observations (dict of arrays or feature matrix), clipped to [-1, 1]."""
        check_is_fitted(self, "model_")
        if _is_obs_dict(X):
            if self.input_ != "observations":
                raise ValueError("the model was fitted on a feature matrix; pass a feature matrix, not observations")
            x = check_array(self._dict_features(X, target_points, tasks, fitting=False))
            if x.shape[1] != self.n_features_in_:
                raise ValueError(f"X has {x.shape[1]} features, but {type(self).__name__} is expecting "
                                 f"{self.n_features_in_} features as input")
        else:
            x = validate_data(self, X, reset=False)
        return np.clip(self.model_.predict(x), -1.0, 1.0)

    # --------------------------------------------------------------------------------
    # operator protocol
    def reset(self, seed: int | None = None) -> None:
        check_is_fitted(self, "model_")
        self._channel = None
        if self.profile is not None:
            self._channel = HumanChannel(self.profile, dim=self.n_outputs_, seed=seed if seed is not None else self.random_state)

    def act(self, obs: Mapping, info: dict) -> np.ndarray:
        check_is_fitted(self, "model_")
        try:
            intent = info["intent"]
            single = {"laser": np.asarray(obs["laser"])[None], "velocity": np.asarray(obs["velocity"])[None],
                      "target_point": np.asarray(intent["target_point"])[None]}
        except (KeyError, TypeError) as exc:
            raise ValueError(f"BehaviourCloningOperator.act needs obs['laser'], obs['velocity'] and "
                             f"info['intent']['target_point'] (missing {exc})") from None
        tasks = np.array([str(intent["task"])]) if self.uses_task_ else None
        u = self.predict(single, tasks=tasks).reshape(-1)
        if getattr(self, "_channel", None) is not None:
            u = self._channel.step(u)
        return u.astype(np.float32)


__all__ = ["BehaviourCloningOperator", "PolicyOperator", "indoor_features", "infer_algorithm", "laser_summary"]
