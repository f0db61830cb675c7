"""``train`` (N seeds of one recipe, curves, models) and ``evaluate`` (success, Fig. 8 metrics).

Output layout of ``train(..., out_dir=OUT)``::

    OUT/config.json            the run's settings (a re-run with other settings is refused)
    OUT/summary.json           the JSON summary train() returns (all seeds, aggregate)
    OUT/seed_<s>/curve.json    learning curve: one row per evaluation (timesteps, success_rate,
                               mean_return, ...), rewritten after every evaluation
    OUT/seed_<s>/curve.csv     the same rows as CSV
    OUT/seed_<s>/result.json   the seed's summary (final evaluation, retention, steps/s)
    OUT/seed_<s>/model.json    the env settings the model was trained with (read by evaluate)
    OUT/seed_<s>/model.zip     the final SB3 model, written last: its presence marks the seed done
    OUT/seed_<s>/logs/         SB3 logger output: progress.csv, and TensorBoard event files when
                               the ``tensorboard`` package is installed

Every file is written atomically (temporary file + ``os.replace``), so an interrupted run
leaves complete files or none; re-running ``train`` with the same ``out_dir`` skips the seeds
whose ``model.zip`` exists and retrains the others from scratch (no mid-run checkpoints).

Seeding: training seed ``s`` seeds the policy and SB3's generators (``PPO(seed=s)``) and the
training environments (env ``i`` gets ``1000 * s + i`` at its first reset, so different
seeds never share an episode); every wrapper draws from its env's seeded reset. Evaluations
use the fixed seeds ``EVAL_SEED_BASE + k`` (never a training seed) and deterministic actions
(``recipe.eval_deterministic``; sampled actions draw from torch's seeded generator).
A recipe's ``pretrain`` (:mod:`~sa_gym.training.pretrain`) runs after the model is built and
before the first evaluation, on demonstration seeds of its own; its figures go to
``result["pretrain"]`` and its environment steps are not counted in the curve's timesteps.
On CPU with one torch thread the same seed gives the same curve (tested, with and without
``pretrain``) on one kind of CPU; another CPU's SIMD kernels change the last bits, and PPO
amplifies them into another curve.
"""

from __future__ import annotations

import csv
import importlib.util
import io
import shutil
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sa_gym._lock import lock_directory
from sa_gym.training._io import atomic_write_bytes, atomic_write_json, atomic_write_text, jsonable, read_json
from sa_gym.training.envs import ASSISTANCE_WRAPPERS, GUIDANCE_WRAPPERS, VEC_ENVS, lookup, make_env, make_vec_env
from sa_gym.training.recipes import Recipe, algorithm_class, algorithm_kwargs, load_recipe

#: evaluation episodes use the seeds EVAL_SEED_BASE + k
EVAL_SEED_BASE = 1_000_000
#: training env i of seed s is seeded ENV_SEED_STRIDE * s + i
ENV_SEED_STRIDE = 1000
#: numeric final-``info`` keys averaged into the curve when present (partial progress)
CURVE_INFO_KEYS = ("truck_load", "cycle", "spilled", "task_progress")


# ============================================================================ evaluation
def _predict_fn(model, deterministic: bool) -> Callable[[Any], np.ndarray]:
    def predict(obs):
        action, _ = model.predict(obs, deterministic=deterministic)
        return action

    return predict


def _stack(observations: list) -> Any:
    first = observations[0]
    if isinstance(first, dict):
        return {k: np.stack([o[k] for o in observations]) for k in first}
    return np.stack(observations)


def run_episodes(predict: Callable[[Any], np.ndarray], make: Callable[[], Any], seeds: Sequence[int],
                 batch_size: int = 8) -> list[dict[str, Any]]:
    """Play one episode per seed with ``predict`` (batched over up to ``batch_size`` envs).

    Each episode starts with ``env.reset(seed=seeds[k])``; with a deterministic policy the
    records do not depend on ``batch_size``. Returns per-episode dicts: ``seed``, ``return``,
    ``length``, ``success``, ``shaping_return`` (the part of ``return`` from a reward-shaping
    wrapper, when there is one) and the final ``info`` (``counters``, :data:`CURVE_INFO_KEYS`).
    """
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds must not be empty: pass at least one evaluation seed")
    envs = [make() for _ in range(min(int(batch_size), len(seeds)))]
    records: list[dict | None] = [None] * len(seeds)
    todo = list(enumerate(seeds))
    active: dict[int, list] = {}  # slot -> [index, obs, return, length, shaping return]
    try:
        while todo or active:
            for slot, env in enumerate(envs):
                if slot not in active and todo:
                    k, s = todo.pop(0)
                    obs, _ = env.reset(seed=s)
                    active[slot] = [k, obs, 0.0, 0, None]
            slots = sorted(active)
            actions = predict(_stack([active[s][1] for s in slots]))
            for j, slot in enumerate(slots):
                rec = active[slot]
                obs, reward, terminated, truncated, info = envs[slot].step(actions[j])
                rec[1] = obs
                rec[2] += float(reward)
                rec[3] += 1
                terms = info.get("reward_terms")
                if isinstance(terms, dict) and "shaping" in terms:
                    rec[4] = (rec[4] or 0.0) + float(terms["shaping"])
                if terminated or truncated:
                    k = rec[0]
                    out = {"seed": seeds[k], "return": rec[2], "length": rec[3],
                           "success": bool(info.get("success", False)), "terminated": bool(terminated)}
                    if rec[4] is not None:
                        out["shaping_return"] = rec[4]
                    for key in CURVE_INFO_KEYS:
                        if isinstance(info.get(key), (int, float, np.integer, np.floating)):
                            out[key] = float(info[key])
                    if "counters" in info:
                        out["counters"] = dict(info["counters"])
                    records[k] = out
                    del active[slot]
    finally:
        for env in envs:
            env.close()
    return records  # type: ignore[return-value]


def fig8_metrics(records: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """The excavator paper's Fig. 8 measures from episode records with ``counters``.

    Each episode's measures are :func:`sa_gym.evaluation.guidance.episode_measures` with the
    time-out rule ``time_limit=None`` and ``n_cycles=None``: ``completion_time`` (s; ``None``
    for an episode whose counters have no completion time), ``n_actions``, ``n_errors``
    (erroneous actions: wrong-direction onsets + collision onsets + spills, see
    :mod:`sa_gym.envs.excavator.counters`), their parts, and ``per_cycle`` with the same keys
    as lists of the completed cycles per episode; ``mean`` over episodes (completion time over
    the completed ones). ``None`` when the records have no counters (indoor envs).
    """
    from sa_gym.evaluation.guidance import METRICS, episode_measures

    cs = [r["counters"] for r in records if "counters" in r]
    if not cs:
        return None
    ms = [episode_measures(c, c["completion_time"] is not None, time_limit=None, n_cycles=None) for c in cs]
    out: dict[str, Any] = {key: [m[key] for m in ms] for key in (
        "completion_time", "n_actions", "n_errors", "wrong_direction", "collisions", "spills")}
    out["per_cycle"] = {key: [m["per_cycle"][key] for m in ms] for key in METRICS}
    done = [t for t in out["completion_time"] if t is not None]
    out["mean"] = {
        "completion_time": float(np.mean(done)) if done else None,
        "completed": len(done),
        "n_actions": float(np.mean(out["n_actions"])),
        "n_errors": float(np.mean(out["n_errors"])),
        "cycles_completed": float(np.mean([m["cycles_completed"] for m in ms])),
    }
    return out


def summarize_episodes(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """Success rate, return and length statistics (+ Fig. 8 metrics) of episode records."""
    rets = np.array([r["return"] for r in records], dtype=float)
    out: dict[str, Any] = {
        "episodes": len(records),
        "seeds": [int(r["seed"]) for r in records],
        "success_rate": float(np.mean([r["success"] for r in records])),
        "mean_return": float(rets.mean()),
        "std_return": float(rets.std()),
        "mean_length": float(np.mean([r["length"] for r in records])),
        "successes": [bool(r["success"]) for r in records],
        "returns": rets.tolist(),
        "lengths": [int(r["length"]) for r in records],
    }
    if all("shaping_return" in r for r in records):  # the env's own reward, shaping removed
        out["mean_env_return"] = float(np.mean([r["return"] - r["shaping_return"] for r in records]))
    for key in CURVE_INFO_KEYS:
        vals = [r[key] for r in records if key in r]
        if vals:
            out[f"mean_{key}"] = float(np.mean(vals))
    fig8 = fig8_metrics(records)
    if fig8 is not None:
        out["fig8"] = fig8
    return out


def _space_mismatch(model_space, env_space) -> str | None:
    from gymnasium import spaces

    if isinstance(model_space, spaces.Dict) and isinstance(env_space, spaces.Dict):
        missing = sorted(set(model_space.spaces) - set(env_space.spaces))
        extra = sorted(set(env_space.spaces) - set(model_space.spaces))
        if missing or extra:
            return f"the model expects observation keys {missing} the env lacks" if missing else \
                f"the env has observation keys {extra} the model was not trained on"
        for k, sp in model_space.spaces.items():
            if sp.shape != env_space.spaces[k].shape:
                return f"observation {k!r} has shape {env_space.spaces[k].shape}, the model expects {sp.shape}"
        return None
    if getattr(model_space, "shape", None) != getattr(env_space, "shape", None):
        return f"observation shape {env_space.shape} differs from the model's {model_space.shape}"
    return None


def _load_model(model_or_path, settings: dict):
    if not isinstance(model_or_path, (str, Path)):
        if not hasattr(model_or_path, "predict"):
            raise TypeError(f"model={model_or_path!r} must be an SB3 model or the path of a saved one")
        return model_or_path, settings
    path = Path(model_or_path)
    if path.is_dir():
        path = path / "model.zip"
    if not path.exists() and path.with_suffix(".zip").exists():
        path = path.with_suffix(".zip")
    if not path.exists():
        raise FileNotFoundError(f"no saved model at {str(model_or_path)!r}")
    sidecar = path.with_suffix(".json")
    if sidecar.exists():
        settings = {**read_json(sidecar), **settings}
    algo = settings.get("algorithm")
    if algo is None:
        from sa_gym.operators.learned import infer_algorithm

        algo = infer_algorithm(path)
    return algorithm_class(algo).load(str(path), device="cpu"), settings


def evaluate(model, env_id: str | None = None, *, guidance: str | None = None, assistance: str | None = None,
             episodes: int = 10, seeds: Sequence[int] | None = None, deterministic: bool = True,
             env_kwargs: Mapping[str, Any] | None = None, wrapper_kwargs: Mapping[str, Any] | None = None,
             assistance_kwargs: Mapping[str, Any] | None = None, intent_observation: bool | None = None,
             max_episode_steps: int | None = None, reward_shaping: str | None = None,
             shaping_kwargs: Mapping[str, Any] | None = None, batch_size: int = 8) -> dict[str, Any]:
    """Evaluate a policy: success rate, returns and, for the excavator, the Fig. 8 metrics.

    Args:
        model: an SB3 model, or the path of a ``model.zip`` (or of its ``seed_<s>`` folder)
            written by :func:`train`; its ``model.json`` supplies every env setting left
            ``None`` here (env id, env kwargs, time limit, intent observation; JSON-able
            wrapper kwargs). A task structure is not stored: pass it again in
            ``wrapper_kwargs`` or the hint factory uses :func:`default_task_structure`.
        env_id: environment id (required for a model object without settings).
        guidance: a :data:`GUIDANCE_WRAPPERS` key; ``None``: the one it was trained with.
            **Retention:** ``guidance="none"`` for a model trained with a guidance wrapper
            whose observation key the plain env lacks evaluates it with that wrapper in its
            retention mode (``WrapperFactory.retention_kwargs``; hint: ``mode="none"``, the
            ``hint`` key all zeros): no guidance reaches the agent, the space is unchanged.
            The result's ``guidance``/``wrapper_kwargs``/``retention`` say what was run.
        assistance: a :data:`ASSISTANCE_WRAPPERS` key (same rules).
        episodes: number of episodes when ``seeds`` is ``None`` (seeds
            ``EVAL_SEED_BASE + k``).
        seeds: explicit reset seeds, one episode each.
        reward_shaping: ``None``: as trained (``model.json``); ``"none"``: off; or a name.
            It changes ``return`` only (``mean_env_return`` is the env's own), never success;
            ``shaping_kwargs`` default to the trained ones.
        deterministic: deterministic (mode) actions.
        batch_size: envs stepped together (one batched ``predict`` per step).

    Returns:
        A JSON-able dict (see :func:`summarize_episodes`) with the settings used.
    """
    settings: dict[str, Any] = {}
    model, settings = _load_model(model, settings)
    if seeds is None:
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
            raise ValueError(f"episodes={episodes!r} must be a positive integer")
        seeds = [EVAL_SEED_BASE + k for k in range(episodes)]
    seeds = [int(s) for s in seeds]
    env_id = env_id if env_id is not None else settings.get("env_id")
    if env_id is None:
        raise ValueError("env_id is required for a model without a model.json (pass env_id=...)")
    trained_g = settings.get("guidance", "none")
    trained_a = settings.get("assistance", "none")
    cfg = {
        "env_id": env_id,
        "env_kwargs": dict(env_kwargs) if env_kwargs is not None else dict(settings.get("env_kwargs") or {}),
        "intent_observation": bool(intent_observation if intent_observation is not None
                                   else settings.get("intent_observation", False)),
        "max_episode_steps": max_episode_steps if max_episode_steps is not None
        else settings.get("max_episode_steps"),
        "reward_shaping": reward_shaping if reward_shaping is not None else settings.get("reward_shaping"),
        "shaping_kwargs": dict(shaping_kwargs) if shaping_kwargs is not None else settings.get("shaping_kwargs"),
    }
    if cfg["reward_shaping"] == "none":
        cfg["reward_shaping"] = None
    retention = []

    def resolve(kind, name, trained, kwargs, stored, registry):
        name = trained if name is None else name
        lookup(registry, kind, name)
        if kwargs is None:
            kwargs = dict(stored or {}) if name == trained and name != "none" else {}
        # a model trained with a wrapper but asked to run without it: the retention mode
        if name == "none" and trained != "none":
            factory = lookup(registry, kind, trained)
            if factory is not None and factory.retention_kwargs is not None:
                retention.append(kind)
                return trained, {**dict(stored or {}), **dict(kwargs), **dict(factory.retention_kwargs)}
        return name, dict(kwargs)

    g, g_kwargs = resolve("guidance", guidance, trained_g, wrapper_kwargs, settings.get("wrapper_kwargs"),
                          GUIDANCE_WRAPPERS)
    a, a_kwargs = resolve("assistance", assistance, trained_a, assistance_kwargs,
                          settings.get("assistance_kwargs"), ASSISTANCE_WRAPPERS)
    # stored kwargs that were not JSON (e.g. a TaskStructure) are placeholders "<Type>": drop them
    g_kwargs = {k: v for k, v in g_kwargs.items() if not (isinstance(v, str) and v.startswith("<"))}
    a_kwargs = {k: v for k, v in a_kwargs.items() if not (isinstance(v, str) and v.startswith("<"))}

    def make():
        return make_env(env_id, guidance=g, assistance=a, env_kwargs=cfg["env_kwargs"],
                        wrapper_kwargs=g_kwargs or None, assistance_kwargs=a_kwargs or None,
                        intent_observation=cfg["intent_observation"],
                        max_episode_steps=cfg["max_episode_steps"], reward_shaping=cfg["reward_shaping"],
                        shaping_kwargs=cfg["shaping_kwargs"] if cfg["reward_shaping"] else None, monitor=False)

    probe = make()
    problem = _space_mismatch(model.observation_space, probe.observation_space)
    probe.close()
    if problem:
        hint = ""
        if trained_g == "none" and guidance not in (None, "none"):
            hint = " (the model was trained without guidance: evaluate it with guidance='none')"
        elif settings == {}:
            hint = (" (for a model trained with guidance, evaluate without it through the wrapper's "
                    "retention mode, e.g. guidance='hint', wrapper_kwargs={'mode': 'none'})")
        raise ValueError(f"cannot evaluate this model on {env_id} with guidance={g!r}, assistance={a!r}: "
                         f"{problem}{hint}")
    records = run_episodes(_predict_fn(model, deterministic), make, seeds, batch_size=batch_size)
    out = summarize_episodes(records)
    out.update({"env_id": env_id, "guidance": g, "assistance": a, "wrapper_kwargs": jsonable(g_kwargs),
                "assistance_kwargs": jsonable(a_kwargs), "retention": retention,
                "deterministic": bool(deterministic)})
    return out


# ============================================================================ training
def _tensorboard_available() -> bool:
    return importlib.util.find_spec("tensorboard") is not None


def _make_callbacks(evaluate_fn, eval_every: int, on_point, total: int, progress: bool, desc: str):
    from stable_baselines3.common.callbacks import BaseCallback

    class CurveCallback(BaseCallback):
        """The learning curve: evaluate at 0, at the first rollout boundary at or after every
        multiple of ``eval_every`` env steps, and the final model."""

        def __init__(self):
            super().__init__()
            self.rows: list[dict] = []
            self.last: dict | None = None
            self.eval_seconds = 0.0
            self._next = 0

        def _evaluate(self):
            t = time.perf_counter()
            res = evaluate_fn(self.model)
            self.eval_seconds += time.perf_counter() - t
            row = {"timesteps": int(self.num_timesteps), "success_rate": res["success_rate"],
                   "mean_return": res["mean_return"], "std_return": res["std_return"],
                   "mean_length": res["mean_length"]}
            for key in ("env_return", *CURVE_INFO_KEYS):
                if f"mean_{key}" in res:
                    row[f"mean_{key}"] = res[f"mean_{key}"]
            if "fig8" in res:
                row["mean_n_actions"] = res["fig8"]["mean"]["n_actions"]
                row["mean_n_errors"] = res["fig8"]["mean"]["n_errors"]
            buf = list(self.model.ep_info_buffer or [])
            row["train_episodes"] = len(buf)
            row["train_success_rate"] = float(np.mean([bool(e.get("success", False)) for e in buf])) if buf else None
            row["train_mean_return"] = float(np.mean([e["r"] for e in buf])) if buf else None
            for k, v in row.items():
                if k != "timesteps" and v is not None:
                    self.logger.record(f"eval/{k}", v)
            self.rows.append(row)
            self.last = res
            on_point(self.rows)
            self._next = (self.num_timesteps // eval_every + 1) * eval_every

        # evaluations at rollout starts: the policy then has been updated on exactly
        # num_timesteps steps (an evaluation inside a rollout would precede its update)
        def _on_training_start(self):
            self._evaluate()

        def _on_rollout_start(self):
            if self.num_timesteps >= self._next:
                self._evaluate()

        def _on_step(self):
            return True

        def _on_training_end(self):
            if self.rows[-1]["timesteps"] != self.num_timesteps:  # the final model, after its last update
                self._evaluate()
            self.logger.dump(self.num_timesteps)

    class ProgressCallback(BaseCallback):
        def _on_training_start(self):
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, desc=desc, unit="step", leave=False, dynamic_ncols=True)

        def _on_step(self):
            self.bar.update(self.training_env.num_envs)
            return True

        def _on_training_end(self):
            self.bar.close()

    curve = CurveCallback()
    return curve, ([curve, ProgressCallback()] if progress else [curve])


def _write_curve(seed_dir: Path, rows: list[dict]) -> None:
    atomic_write_json(seed_dir / "curve.json", rows)
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=keys, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in keys})
    atomic_write_text(seed_dir / "curve.csv", buf.getvalue())


def steps_to_threshold(rows: Sequence[Mapping[str, Any]], threshold: float) -> int | None:
    """First curve timesteps whose evaluation success rate reaches ``threshold`` (or ``None``)."""
    for r in rows:
        if r["success_rate"] >= threshold:
            return int(r["timesteps"])
    return None


def compare_learning_speed(guided: Mapping[str, Any], unguided: Mapping[str, Any], target: float = 0.5,
                           names: tuple[str, str, str] = ("guided", "unguided", "hints")) -> dict[str, Any]:
    """Steps-to-threshold ratio guided / unguided of two :func:`train` summaries, with censoring.

    A seed that never reached the threshold counts as its budget (``num_timesteps``): a lower
    bound on its true steps. So when every guided seed reached it but some unguided ones did
    not, the ratio of the means is *at most* ``guided mean / censored unguided mean``; in the
    opposite case it is *at least* the censored ratio. Returns ``ratio`` (exact when every seed
    of both reached the threshold), ``bound`` (``"exact"``, ``"upper"``, ``"lower"`` or
    ``None`` when nothing can be said), ``target_met`` (ratio <= ``target``; ``None`` when
    undetermined) and a ``statement`` naming the conditions and the help by ``names``
    (e.g. ``("assisted", "unassisted", "assistance")``).

    Also the reliability and the paired view, which the ratio of means hides: ``guided_reached``
    and ``unguided_reached`` (seeds that reached the threshold), ``reach_p`` (Fisher's exact
    test, two-sided, of those counts) and ``paired``: over the seeds both summaries trained
    and both reached the threshold with, how often the guided run got there in fewer steps
    (``faster``), as many (``equal``) or more (``slower``), with ``sign_p``, the two-sided sign
    test of faster against slower (ties left out; ``None`` without untied pairs)."""
    from scipy.stats import binomtest, fisher_exact

    def side(summary):
        runs = summary["seeds"].values()
        vals = [r["steps_to_threshold"] for r in runs]
        cens = [int(r["num_timesteps"]) if t is None else int(t) for r, t in zip(runs, vals)]
        n = sum(v is not None for v in vals)
        return vals, float(np.mean(cens)), n == len(vals), n

    g, g_mean, g_all, g_n = side(guided)
    u, u_mean, u_all, u_n = side(unguided)
    thr = guided["aggregate"]["success_threshold"]
    a_name, b_name, help_name = names
    counts = f"{g_n}/{len(g)} {a_name} and {u_n}/{len(u)} {b_name} seeds reached success {thr}"
    bound = ("exact" if g_all and u_all else "upper" if g_all else "lower" if u_all else None)
    ratio, met = None, None
    if bound is None:
        text = f"{counts}: whether learning is faster with {help_name} cannot be told from this budget."
    elif u_mean == 0:  # every unguided seed was there at step 0, before any training
        ratio, met = (None, None) if g_mean == 0 else (float("inf"), False)
        text = (f"{counts}; every {b_name} seed was at the threshold before any training (step 0), so "
                f"learning cannot be faster with {help_name} here.")
    else:
        ratio = g_mean / u_mean
        met = {"exact": ratio <= target, "upper": True if ratio <= target else None,
               "lower": False if ratio > target else None}[bound]
        rel = {"exact": "", "upper": "at most ", "lower": "at least "}[bound]
        cens = "" if bound == "exact" else " (seeds that never reached it counted at their budget)"
        text = (f"{counts}; mean steps {a_name} {g_mean:.0f}, {b_name} {u_mean:.0f}{cens}: ratio {rel}{ratio:.2f} "
                f"(target <= {target}).")
    reach_p = float(fisher_exact([[g_n, len(g) - g_n], [u_n, len(u) - u_n]])[1])
    common = [k for k in guided["seeds"] if k in unguided["seeds"]]
    diffs = [guided["seeds"][k]["steps_to_threshold"] - unguided["seeds"][k]["steps_to_threshold"] for k in common
             if guided["seeds"][k]["steps_to_threshold"] is not None
             and unguided["seeds"][k]["steps_to_threshold"] is not None]
    paired = {"seeds": len(diffs), "faster": sum(d < 0 for d in diffs), "equal": sum(d == 0 for d in diffs),
              "slower": sum(d > 0 for d in diffs)}
    untied = paired["faster"] + paired["slower"]
    paired["sign_p"] = float(binomtest(paired["faster"], untied, 0.5).pvalue) if untied else None
    text += f" Reaching it: Fisher's exact p = {reach_p:.2f}."
    if diffs:
        text += (f" On the {len(diffs)} seed{'s' if len(diffs) != 1 else ''} both reached it, {a_name} got there "
                 f"first in {paired['faster']}, at the same evaluation in {paired['equal']}, later in "
                 f"{paired['slower']}" + (f" (sign test p = {paired['sign_p']:.3f})." if untied else "."))
    return {"guided_steps": g, "unguided_steps": u, "guided_mean": g_mean, "unguided_mean": u_mean,
            "ratio": ratio, "bound": bound, "target": target, "target_met": met,
            "guided_reached": g_n, "unguided_reached": u_n, "reach_p": reach_p, "paired": paired, "statement": text}


def _aggregate(results: Mapping[int, Mapping[str, Any]], threshold: float) -> dict[str, Any]:
    def stats(values):
        vals = [v for v in values if v is not None]
        return {"values": list(values), "mean": float(np.mean(vals)) if vals else None,
                "std": float(np.std(vals)) if vals else None, "n": len(vals)}

    seeds = sorted(results)
    curves = [results[s]["curve"] for s in seeds]
    n = min((len(c) for c in curves), default=0)
    curve = {"timesteps": [int(curves[0][i]["timesteps"]) for i in range(n)] if n else []}
    for key in ("success_rate", "mean_return"):
        m = np.array([[c[i][key] for i in range(n)] for c in curves], dtype=float) if n else np.zeros((0, 0))
        curve[f"{key}_mean"] = m.mean(axis=0).tolist() if n else []
        curve[f"{key}_std"] = m.std(axis=0).tolist() if n else []
    out = {
        "seeds": seeds,
        "final_success_rate": stats([results[s]["final"]["success_rate"] for s in seeds]),
        "final_mean_return": stats([results[s]["final"]["mean_return"] for s in seeds]),
        "steps_to_threshold": stats([results[s]["steps_to_threshold"] for s in seeds]),
        "success_threshold": threshold,
        "curve": curve,
    }
    if all("retention" in results[s] for s in seeds) and seeds:
        out["retention_success_rate"] = stats([results[s]["retention"]["success_rate"] for s in seeds])
    if all("fig8" in results[s]["final"] for s in seeds) and seeds:
        out["final_fig8"] = {k: stats([results[s]["final"]["fig8"]["mean"][k] for s in seeds])
                             for k in ("completion_time", "n_actions", "n_errors")}
    return out


def _check_seeds(seeds) -> list[int]:
    if isinstance(seeds, (int, np.integer)) and not isinstance(seeds, bool):
        raise ValueError(f"seeds={seeds!r} must be a sequence of seeds, e.g. range({seeds}) or (0, 1, 2)")
    seeds = list(seeds)
    if not seeds or any(isinstance(s, bool) or not isinstance(s, (int, np.integer)) or s < 0 for s in seeds):
        raise ValueError(f"seeds={seeds!r} must be a non-empty sequence of non-negative integers")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds={seeds!r} contains duplicates")
    return [int(s) for s in seeds]


@dataclass(frozen=True)
class TrainingPlan:
    """Everything a training run needs, validated before any work (:func:`plan_training`)."""

    recipe: Recipe
    guidance: str
    assistance: str
    seeds: tuple[int, ...]
    wrapper_kwargs: Mapping[str, Any]
    assistance_kwargs: Mapping[str, Any]
    algo_kwargs: Mapping[str, Any]
    shaping_kwargs: Mapping[str, Any] | None
    eval_seeds: tuple[int, ...]
    vec_env: str = "auto"
    retention: bool = True

    @property
    def env_args(self) -> dict[str, Any]:
        rec = self.recipe
        return dict(env_kwargs=rec.env_kwargs, intent_observation=rec.intent_observation,
                    max_episode_steps=rec.max_episode_steps, reward_shaping=rec.reward_shaping,
                    shaping_kwargs=self.shaping_kwargs)

    def run_config(self) -> dict[str, Any]:
        """The run's settings as ``OUT/config.json`` records them."""
        return jsonable({"recipe": self.recipe.to_dict(), "guidance": self.guidance, "assistance": self.assistance,
                         "wrapper_kwargs": jsonable(dict(self.wrapper_kwargs)),
                         "assistance_kwargs": jsonable(dict(self.assistance_kwargs)),
                         "eval_seeds": list(self.eval_seeds)})

    def make_eval_env(self):
        """One evaluation env: the recipe's env with the run's guidance and assistance."""
        return make_env(self.recipe.env_id, guidance=self.guidance, assistance=self.assistance,
                        wrapper_kwargs=dict(self.wrapper_kwargs) or None,
                        assistance_kwargs=dict(self.assistance_kwargs) or None, monitor=False, **self.env_args)

    def model_settings(self, seed: int, num_timesteps: int) -> dict[str, Any]:
        """``seed_<s>/model.json``: the env settings the model was trained with (read by
        :func:`evaluate`)."""
        rec = self.recipe
        return {"algorithm": rec.algorithm, "recipe": rec.name, "env_id": rec.env_id,
                "env_kwargs": rec.env_kwargs, "max_episode_steps": rec.max_episode_steps,
                "intent_observation": rec.intent_observation, "reward_shaping": rec.reward_shaping,
                "shaping_kwargs": self.shaping_kwargs, "guidance": self.guidance,
                "assistance": self.assistance, "wrapper_kwargs": jsonable(dict(self.wrapper_kwargs)),
                "assistance_kwargs": jsonable(dict(self.assistance_kwargs)), "seed": seed,
                "num_timesteps": int(num_timesteps)}


def plan_training(recipe: str | Path | Recipe | Mapping[str, Any], env_id: str | None = None, *,
                  guidance: str = "none", assistance: str = "none", seeds: Sequence[int] = (0, 1, 2, 3, 4),
                  total_timesteps: int | None = None, env_kwargs: Mapping[str, Any] | None = None,
                  wrapper_kwargs: Mapping[str, Any] | None = None,
                  assistance_kwargs: Mapping[str, Any] | None = None, n_envs: int | None = None,
                  eval_every: int | None = None, eval_episodes: int | None = None, vec_env: str = "auto",
                  retention: bool = True) -> TrainingPlan:
    """Step 1 of :func:`train` (same arguments): the recipe with the overrides applied, the
    wrapper factories and the hyperparameters, all validated before any work."""
    rec = load_recipe(recipe)
    changes: dict[str, Any] = {}
    if env_id is not None:
        changes["env_id"] = env_id
    if env_kwargs:
        changes["env_kwargs"] = {**rec.env_kwargs, **dict(env_kwargs)}
    for name, value in (("total_timesteps", total_timesteps), ("n_envs", n_envs), ("eval_every", eval_every),
                        ("eval_episodes", eval_episodes)):
        if value is not None:
            changes[name] = value
    rec = rec.replace(**changes) if changes else rec
    seeds = _check_seeds(seeds)
    if vec_env not in VEC_ENVS:
        raise ValueError(f"vec_env={vec_env!r} must be one of {list(VEC_ENVS)} ('auto': the native vector env "
                         "where it supports the run, else DummyVecEnv)")
    lookup(GUIDANCE_WRAPPERS, "guidance", guidance)
    lookup(ASSISTANCE_WRAPPERS, "assistance", assistance)
    algo_kwargs = algorithm_kwargs(rec)  # validates the hyperparameters before any work
    shaping_kwargs = {"gamma": float(rec.hyperparameters.get("gamma", 0.99))} if rec.reward_shaping else None
    return TrainingPlan(recipe=rec, guidance=guidance, assistance=assistance, seeds=tuple(seeds),
                        wrapper_kwargs=dict(wrapper_kwargs or {}), assistance_kwargs=dict(assistance_kwargs or {}),
                        algo_kwargs=algo_kwargs, shaping_kwargs=shaping_kwargs,
                        eval_seeds=tuple(EVAL_SEED_BASE + k for k in range(rec.eval_episodes)),
                        vec_env=vec_env, retention=bool(retention))


def _claim_run_folder(out: Path, config: Mapping[str, Any]) -> None:
    """Step 2 of :func:`train`: record the run's settings in ``out/config.json``, or refuse a
    folder that holds a run with other settings (``ValueError``)."""
    if not (out / "config.json").exists():
        atomic_write_json(out / "config.json", dict(config))
        return
    old = read_json(out / "config.json")

    def settings(c):  # the recipe's description is prose: rewording it changes no result
        return {**c, "recipe": {k: v for k, v in (c.get("recipe") or {}).items() if k != "description"}}

    old_s, new_s = settings(old), settings(config)
    diff = sorted(k for k in set(old_s) | set(new_s) if old_s.get(k) != new_s.get(k))
    if diff:
        detail = "; ".join(f"{k}: {old.get(k)!r} -> {config.get(k)!r}" for k in diff)[:600]
        raise ValueError(f"out_dir={str(out)!r} holds a run with other settings ({detail}); "
                         "use another out_dir or delete it")


def _retention_result(plan: TrainingPlan, model) -> dict[str, Any] | None:
    """The final model evaluated with the guidance / assistance switched to their retention
    modes (``None`` when neither wrapper has one, or ``plan.retention`` is off)."""
    g_factory = lookup(GUIDANCE_WRAPPERS, "guidance", plan.guidance)
    a_factory = lookup(ASSISTANCE_WRAPPERS, "assistance", plan.assistance)
    g_off = g_factory.retention_kwargs if g_factory is not None else None
    a_off = a_factory.retention_kwargs if a_factory is not None else None
    off = [kind for kind, o in (("guidance", g_off), ("assistance", a_off)) if o is not None]
    if not (plan.retention and off):
        return None
    rec = plan.recipe
    res = evaluate(model, rec.env_id, guidance=plan.guidance, assistance=plan.assistance, seeds=list(plan.eval_seeds),
                   wrapper_kwargs={**plan.wrapper_kwargs, **(g_off or {})},
                   assistance_kwargs={**plan.assistance_kwargs, **(a_off or {})}, env_kwargs=rec.env_kwargs,
                   intent_observation=rec.intent_observation, max_episode_steps=rec.max_episode_steps,
                   reward_shaping=rec.reward_shaping or "none", shaping_kwargs=plan.shaping_kwargs,
                   deterministic=rec.eval_deterministic)
    res["retention"] = off
    return res


def train_seed(plan: TrainingPlan, seed: int, seed_dir: Path, *, shown_dir: Path | None = None,
               log_formats: Sequence[str] = ("csv",), progress: bool = True) -> dict[str, Any]:
    """Step 3 of :func:`train`: train one seed from scratch in ``seed_dir`` (module docstring:
    seeding, files), evaluate it along the way and at the end (and without help, for the
    retention test); write ``result.json``, ``model.json`` and, last, ``model.zip``. A seed
    whose ``model.zip`` exists is not retrained: its ``result.json`` is returned with
    ``skipped=True``. ``shown_dir``: the folder the JSON files name (default ``seed_dir``)."""
    rec = plan.recipe
    shown = Path(seed_dir) if shown_dir is None else Path(shown_dir)
    if (seed_dir / "model.zip").exists():
        return {**read_json(seed_dir / "result.json"), "skipped": True, "model": str(shown / "model.zip"),
                "logs": str(shown / "logs")}
    if (seed_dir / "logs").exists():  # an interrupted attempt: start the seed afresh
        shutil.rmtree(seed_dir / "logs")
    from stable_baselines3.common.logger import configure

    import torch

    log_formats = list(log_formats)
    threads = torch.get_num_threads()
    torch.set_num_threads(rec.torch_threads)  # the recipe's threads: the same seed, the same curve
    venv = make_vec_env(rec.env_id, rec.n_envs, ENV_SEED_STRIDE * seed, plan.guidance, plan.assistance,
                        wrapper_kwargs=dict(plan.wrapper_kwargs) or None,
                        assistance_kwargs=dict(plan.assistance_kwargs) or None, vec_env=plan.vec_env,
                        **plan.env_args)
    try:
        model = algorithm_class(rec.algorithm)(rec.policy, venv, seed=seed, verbose=0, device="cpu",
                                               **plan.algo_kwargs)
        venv.seed(ENV_SEED_STRIDE * seed)  # the constructor re-seeded the envs with `seed`
        model.set_logger(configure(str(seed_dir / "logs"), log_formats))
        pre = None
        if rec.pretrain is not None:
            from sa_gym.training.pretrain import pretrain

            t_pre = time.perf_counter()
            # the teacher demonstrates in the learner's own (wrapped) env
            pre = pretrain(model, plan.make_eval_env, rec.pretrain, seed=seed, seed_stride=ENV_SEED_STRIDE,
                           gamma=float(rec.hyperparameters.get("gamma", 0.99)))
            pre["seconds"] = time.perf_counter() - t_pre

        def evaluate_fn(m):
            return summarize_episodes(run_episodes(_predict_fn(m, rec.eval_deterministic), plan.make_eval_env,
                                                   list(plan.eval_seeds)))

        curve_cb, callbacks = _make_callbacks(evaluate_fn, rec.eval_every,
                                              lambda rows, d=seed_dir: _write_curve(d, rows),
                                              rec.total_timesteps, progress, f"seed {seed}")
        t0 = time.perf_counter()
        model.learn(total_timesteps=rec.total_timesteps, callback=callbacks)
        wall = time.perf_counter() - t0
        retention = _retention_result(plan, model)
    finally:
        venv.close()
        torch.set_num_threads(threads)
    result = {
        "seed": seed,
        "num_timesteps": int(model.num_timesteps),
        "wall_seconds": wall,
        "eval_seconds": curve_cb.eval_seconds,
        "steps_per_second": model.num_timesteps / max(wall - curve_cb.eval_seconds, 1e-9),
        "curve": curve_cb.rows,
        "final": curve_cb.last,
        "steps_to_threshold": steps_to_threshold(curve_cb.rows, rec.success_threshold),
        "pretrain": pre,
        "model": str(shown / "model.zip"),
        "logs": str(shown / "logs"),
        "log_formats": log_formats,
    }
    if retention is not None:
        result["retention"] = retention
    atomic_write_json(seed_dir / "result.json", result)
    atomic_write_json(seed_dir / "model.json", plan.model_settings(seed, model.num_timesteps))
    atomic_write_bytes(seed_dir / "model.zip", lambda f, m=model: m.save(f))  # last: marks the seed done
    return jsonable(result)


def summarize_training(plan: TrainingPlan, results: Mapping[int, Mapping[str, Any]], shown_dir: Path,
                       log_formats: Sequence[str]) -> dict[str, Any]:
    """Step 4 of :func:`train`: the run's summary (settings, every seed, the aggregate)."""
    rec = plan.recipe
    return {"out_dir": str(shown_dir), "recipe": rec.name, "env_id": rec.env_id, "guidance": plan.guidance,
            "assistance": plan.assistance, "total_timesteps": rec.total_timesteps, "n_envs": rec.n_envs,
            "eval_seeds": list(plan.eval_seeds), "log_formats": list(log_formats),
            "seeds": {str(s): results[s] for s in plan.seeds},
            "aggregate": _aggregate(results, rec.success_threshold)}


def train(recipe: str | Path | Recipe | Mapping[str, Any], env_id: str | None = None, *, guidance: str = "none",
          assistance: str = "none", seeds: Sequence[int] = (0, 1, 2, 3, 4), total_timesteps: int | None = None,
          out_dir: str | Path = "runs/train", progress: bool = True, env_kwargs: Mapping[str, Any] | None = None,
          wrapper_kwargs: Mapping[str, Any] | None = None, assistance_kwargs: Mapping[str, Any] | None = None,
          n_envs: int | None = None, eval_every: int | None = None, eval_episodes: int | None = None,
          vec_env: str = "auto", retention: bool = True,
          record_dir: str | Path | None = None, executor=None) -> dict[str, Any]:
    """Train one recipe on several seeds; save models, learning curves and logs; summarize:
    :func:`plan_training` -> the run folder's settings -> :func:`train_seed` per seed ->
    :func:`summarize_training` (``out_dir/summary.json``).

    Args:
        recipe: a bundled recipe name (``"ppo_excavator"``), a path, a :class:`Recipe` or dict.
        env_id: overrides ``recipe.env_id``.
        guidance / assistance: registry keys (:data:`GUIDANCE_WRAPPERS`,
            :data:`ASSISTANCE_WRAPPERS`); ``wrapper_kwargs`` / ``assistance_kwargs`` go to
            their factories (the same objects for every env and seed).
        seeds: training seeds; each seed is trained from scratch in ``out_dir/seed_<s>``.
        total_timesteps: budget per seed (overrides the recipe; PPO rounds it up to whole
            rollouts of ``n_envs * n_steps`` steps: the summary reports the real count).
        out_dir: output folder (layout in the module docstring); seeds with a ``model.zip``
            are skipped, a folder of a run with other settings is refused (``ValueError``).
        progress: tqdm bars over seeds and steps.
        env_kwargs: merged over ``recipe.env_kwargs``.
        n_envs, eval_every, eval_episodes: override the recipe.
        vec_env: ``"auto"`` (the native vector env where it supports the run, else
            ``DummyVecEnv``), ``"native"``, ``"dummy"`` or ``"subproc"`` (:func:`make_vec_env`).
        retention: with a guidance/assistance wrapper that has a retention mode, also evaluate
            each final model without the help (``result["retention"]``).
        record_dir: the folder named in the JSON files (``out_dir``, ``model``, ``logs``;
            default ``out_dir``): for a run built in a scratch folder and moved to
            ``record_dir`` afterwards, so that every recorded path exists once it is in place.

        executor: where the seeds run (:mod:`sa_gym.executors`; default the current one, else
            one after the other here): :func:`train_runs`.

    One run per ``out_dir``: the lock ``out_dir/.sa_gym.lock`` (:mod:`sa_gym._lock`) is held
    while training; a second run on the same folder raises
    :class:`~sa_gym._lock.DirectoryBusyError` before touching anything.

    Returns:
        The JSON-able summary also written to ``out_dir/summary.json``: settings, one result
        per seed (curve, final evaluation, retention, steps_to_threshold, steps/s) and the
        aggregate over seeds.
    """
    from sa_gym.executors import current_executor

    executor = executor if executor is not None else current_executor()
    return train_runs([dict(recipe=recipe, env_id=env_id, guidance=guidance, assistance=assistance, seeds=seeds,
                            total_timesteps=total_timesteps, out_dir=out_dir, env_kwargs=env_kwargs,
                            wrapper_kwargs=wrapper_kwargs, assistance_kwargs=assistance_kwargs, n_envs=n_envs,
                            eval_every=eval_every, eval_episodes=eval_episodes, vec_env=vec_env,
                            retention=retention, record_dir=record_dir)], executor, progress=progress)[0]


def _seed_unit(unit: tuple[int, int], plans: Sequence[TrainingPlan], dirs: Sequence[tuple[str, str]],
               log_formats: Sequence[str], progress: bool = False) -> dict[str, Any]:
    """One executor unit of :func:`train_runs`: seed ``unit[1]`` of run ``unit[0]``."""
    run, seed = unit
    out, shown = (Path(d) for d in dirs[run])
    return train_seed(plans[run], seed, out / f"seed_{seed}", shown_dir=shown / f"seed_{seed}",
                      log_formats=log_formats, progress=progress)


def train_runs(runs: Sequence[Mapping[str, Any]], executor=None, *, progress: bool = True) -> list[dict[str, Any]]:
    """Several :func:`train` runs (each a dict of its keyword arguments: ``recipe``,
    ``out_dir``, ``seeds``, ...) with every seed of every run one unit of ``executor``
    (:mod:`sa_gym.executors`; default the current one, else a loop here): conditions x seeds
    run side by side.

    Every plan is validated and every run folder locked and claimed (``config.json``) before
    any unit starts; the units write only their own ``seed_<s>/`` files (finished seeds are
    skipped, as in :func:`train`), and the driver writes each ``summary.json`` at the end.
    On a cluster the output folders must be on a filesystem every node shares. A seed that
    raises is reported (:class:`~sa_gym.executors.UnitsFailed`) after the others finish;
    re-running trains only what is missing. Returns the summaries in the order of ``runs``.
    """
    import contextlib

    from sa_gym.executors import default_executor

    executor = default_executor() if executor is None else executor  # here: stop at a failed seed
    plans, dirs = [], []
    for kw in runs:
        kw = dict(kw)
        out = Path(kw.pop("out_dir", "runs/train"))
        record_dir = kw.pop("record_dir", None)
        kw.pop("progress", None)
        plans.append(plan_training(kw.pop("recipe"), kw.pop("env_id", None), **kw))
        dirs.append((str(out), str(out if record_dir is None else Path(record_dir))))
    if len({d for d, _ in dirs}) != len(dirs):
        raise ValueError(f"runs share an out_dir ({[d for d, _ in dirs]}); give every run its own folder")
    log_formats = ["csv"] + (["tensorboard"] if _tensorboard_available() else [])
    with contextlib.ExitStack() as stack:
        for (out, _), plan in zip(dirs, plans):
            stack.enter_context(lock_directory(Path(out)))
            _claim_run_folder(Path(out), plan.run_config())
        units = [(r, seed) for r, plan in enumerate(plans) for seed in plan.seeds]
        p0 = plans[0]
        desc = (f"{p0.recipe.name} guidance={p0.guidance} assistance={p0.assistance}" if len(plans) == 1
                else f"{p0.recipe.name}: runs x seeds")
        # a bar over each seed's steps too when the seeds run one after the other in this process
        in_process = executor.is_local and getattr(executor, "n_jobs", 1) == 1
        out = executor.map(_seed_unit, units, shared={"plans": plans, "dirs": dirs, "log_formats": log_formats,
                                                      "progress": bool(progress and in_process)},
                           resources={"num_cpus": max(int(p.recipe.torch_threads) for p in plans)},
                           progress=progress, desc=desc)
        results: list[dict[int, dict]] = [{} for _ in plans]
        for (r, seed), res in zip(units, out):
            results[r][seed] = res
        summaries = []
        for (d, shown), plan, res in zip(dirs, plans, results):
            summary = summarize_training(plan, res, Path(shown), log_formats)
            atomic_write_json(Path(d) / "summary.json", summary)
            summaries.append(jsonable(summary))
    return summaries


def format_summary(summary: Mapping[str, Any]) -> str:
    """A Markdown table of a :func:`train` summary (one row per seed, then the mean)."""
    rows = ["| seed | steps | final success | final return | steps to threshold | retention success | steps/s |",
            "|---|---|---|---|---|---|---|"]

    def fmt(v, spec=".2f"):
        return "-" if v is None else format(v, spec)

    for s, r in summary["seeds"].items():
        ret = r.get("retention", {}).get("success_rate") if r.get("retention") else None
        rows.append(f"| {s}{' (reused)' if r.get('skipped') else ''} | {r['num_timesteps']} | "
                    f"{fmt(r['final']['success_rate'])} | {fmt(r['final']['mean_return'])} | "
                    f"{fmt(r['steps_to_threshold'], 'd')} | {fmt(ret)} | {fmt(r['steps_per_second'], '.0f')} |")
    agg = summary["aggregate"]
    fs, fr = agg["final_success_rate"], agg["final_mean_return"]
    rows.append(f"| mean | | {fmt(fs['mean'])} +- {fmt(fs['std'])} | {fmt(fr['mean'])} +- {fmt(fr['std'])} | "
                f"{agg['steps_to_threshold']['n']}/{len(agg['seeds'])} reached {agg['success_threshold']} | "
                f"{fmt((agg.get('retention_success_rate') or {}).get('mean'))} | |")
    return "\n".join(rows)


__all__ = ["CURVE_INFO_KEYS", "EVAL_SEED_BASE", "ENV_SEED_STRIDE", "compare_learning_speed", "evaluate", "fig8_metrics", "format_summary",
           "plan_training", "run_episodes", "steps_to_threshold", "summarize_episodes", "summarize_training",
           "train", "train_runs", "train_seed", "TrainingPlan"]

