"""Behaviour-cloning initialisation from a scripted teacher (a recipe's ``pretrain`` field).

Before PPO, the policy watches a few demonstrations of a teacher (the scripted expert) in
*its own* environment -- the same wrappers, so a guided learner sees the hints and an unguided
one does not -- and is fitted to them:

1. **Demonstrations** (:func:`collect_teacher_data`): ``episodes`` episodes, seeded
   :data:`PRETRAIN_SEED_BASE` ``+ ENV_SEED_STRIDE * seed + k`` (never a training or evaluation
   seed). With ``dart_noise > 0`` the executed levers are the teacher's plus Gaussian noise
   while the recorded label is the teacher's clean action (DART, Laskey et al. 2017): the
   data then covers the states a slightly wrong learner drifts into, and how to recover.
2. **Cloning** (:func:`behaviour_clone`): the policy's mean action is regressed onto the labels
   (squared error; the exploration noise ``log_std`` is left at the recipe's
   ``log_std_init``), and the value head onto the demonstrations' discounted returns
   (weight ``value_weight``), so PPO's first advantages are not noise around a zero critic.

The teacher reads the environment's ``info`` (ground-truth phase and key poses): it is the
*demonstrator*, privileged like a human expert who knows the task; the learner only ever sees
its observation. Both conditions of a guidance study get the same teacher, episodes and
settings, so a difference in learning speed comes from what the learner observes.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

#: demonstration episode ``k`` of training seed ``s`` is seeded
#: ``PRETRAIN_SEED_BASE + ENV_SEED_STRIDE * s + k``
PRETRAIN_SEED_BASE = 2_000_000


def _excavator_expert(seed: int, **kwargs: Any):
    from sa_gym.operators.excavator import ExcavatorExpert

    return ExcavatorExpert(seed=seed, **kwargs)


#: teacher name (a recipe's ``pretrain.teacher``) -> ``factory(seed, **teacher_kwargs)``
#: returning an operator with ``reset(seed)`` and ``act(obs, info)``
TEACHERS: dict[str, Callable[..., Any]] = {"excavator_expert": _excavator_expert}

#: the ``pretrain`` settings and their defaults (``teacher`` has none)
PRETRAIN_DEFAULTS: dict[str, Any] = {
    "episodes": 5,
    "dart_noise": 0.2,
    "epochs": 50,
    "batch_size": 256,
    "learning_rate": 1e-3,
    "value_weight": 0.1,
    "teacher_kwargs": {},
}


def check_pretrain(config: Mapping[str, Any] | None, where: str = "pretrain") -> dict[str, Any] | None:
    """Validate a ``pretrain`` mapping and fill in :data:`PRETRAIN_DEFAULTS` (``None`` passes)."""
    if config is None:
        return None
    if not isinstance(config, Mapping):
        raise ValueError(f"{where} must be a JSON object or null, got {type(config).__name__}")
    unknown = sorted(set(config) - set(PRETRAIN_DEFAULTS) - {"teacher"})
    if unknown:
        raise ValueError(f"{where}: unknown keys {unknown}; the keys are {['teacher', *PRETRAIN_DEFAULTS]}")
    teacher = config.get("teacher")
    if teacher not in TEACHERS:
        raise ValueError(f"{where}.teacher={teacher!r} is not known; use one of {sorted(TEACHERS)}")
    out = {"teacher": teacher, **PRETRAIN_DEFAULTS, **dict(config)}
    for key in ("episodes", "epochs", "batch_size"):
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ValueError(f"{where}.{key}={v!r} must be a positive integer")
    for key, positive in (("dart_noise", False), ("learning_rate", True), ("value_weight", False)):
        v = out[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0 \
                or (positive and v == 0):
            raise ValueError(f"{where}.{key}={v!r} must be a finite number {'> 0' if positive else '>= 0'}")
    if not isinstance(out["teacher_kwargs"], Mapping):
        raise ValueError(f"{where}.teacher_kwargs must be a JSON object, got {out['teacher_kwargs']!r}")
    out["teacher_kwargs"] = dict(out["teacher_kwargs"])
    return out


def collect_teacher_data(make_env: Callable[[], Any], teacher_factory: Callable[[int], Any], seeds, *,
                         dart_noise: float = 0.0, gamma: float = 0.99, noise_seed: int = 0) -> dict[str, Any]:
    """One teacher episode per env seed; returns the stacked observations, the teacher's
    (clean) actions, the discounted returns of the executed episode from each step, and the
    counts (``n_steps``, ``n_episodes``, ``success_rate``)."""
    env = make_env()
    rng = np.random.default_rng(noise_seed)
    obs_rows, actions, returns, successes = [], [], [], []
    try:
        low, high = env.action_space.low, env.action_space.high
        for s in seeds:
            teacher = teacher_factory(int(s))
            obs, info = env.reset(seed=int(s))
            teacher.reset(int(s))
            rewards = []
            while True:
                a = np.asarray(teacher.act(obs, info), dtype=np.float32)
                obs_rows.append(obs)
                actions.append(a)
                u = a + rng.normal(0.0, dart_noise, size=a.shape) if dart_noise > 0 else a
                obs, r, terminated, truncated, info = env.step(np.clip(u, low, high).astype(np.float32))
                rewards.append(float(r))
                if terminated or truncated:
                    break
            successes.append(bool(info.get("success", False)))
            g, ret = 0.0, []
            for r in reversed(rewards):
                g = r + gamma * g
                ret.append(g)
            returns.extend(reversed(ret))
    finally:
        env.close()
    if isinstance(obs_rows[0], Mapping):
        obs_arr: Any = {key: np.stack([np.asarray(o[key]) for o in obs_rows]) for key in obs_rows[0]}
    else:
        obs_arr = np.stack(obs_rows)
    return {"observations": obs_arr, "actions": np.stack(actions), "returns": np.asarray(returns, np.float32),
            "n_steps": len(actions), "n_episodes": len(successes), "success_rate": float(np.mean(successes))}


def behaviour_clone(model, data: Mapping[str, Any], *, epochs: int = 50, batch_size: int = 256,
                    learning_rate: float = 1e-3, value_weight: float = 0.1) -> dict[str, float]:
    """Fit an SB3 actor-critic policy's mean action (and value head) to teacher data in place.

    Mini-batches are drawn with torch's generator (seeded by the model's ``seed``). Returns the
    mean action and value losses of the first and the last epoch."""
    import torch

    policy = model.policy
    policy.set_training_mode(True)
    obs_t, _ = policy.obs_to_tensor(data["observations"])
    act_t = torch.as_tensor(np.asarray(data["actions"]), dtype=torch.float32, device=policy.device)
    ret_t = torch.as_tensor(np.asarray(data["returns"]), dtype=torch.float32, device=policy.device)
    params = [p for name, p in policy.named_parameters() if name != "log_std"]
    opt = torch.optim.Adam(params, lr=float(learning_rate))
    n = act_t.shape[0]
    history = []
    for _ in range(int(epochs)):
        perm = torch.randperm(n)
        a_sum = v_sum = 0.0
        for i in range(0, n, int(batch_size)):
            idx = perm[i:i + int(batch_size)]
            batch = {k: v[idx] for k, v in obs_t.items()} if isinstance(obs_t, dict) else obs_t[idx]
            mean = policy.get_distribution(batch).mode()
            a_loss = ((mean - act_t[idx]) ** 2).sum(-1).mean()
            v_loss = ((policy.predict_values(batch).squeeze(-1) - ret_t[idx]) ** 2).mean()
            loss = a_loss + float(value_weight) * v_loss
            opt.zero_grad()
            loss.backward()
            opt.step()
            a_sum += float(a_loss.detach()) * idx.shape[0]
            v_sum += float(v_loss.detach()) * idx.shape[0]
        history.append((a_sum / n, v_sum / n))
    policy.set_training_mode(False)
    return {"action_loss_first": history[0][0], "action_loss_last": history[-1][0],
            "value_loss_first": history[0][1], "value_loss_last": history[-1][1]}


def pretrain(model, make_env: Callable[[], Any], config: Mapping[str, Any], *, seed: int, seed_stride: int,
             gamma: float) -> dict[str, Any]:
    """Demonstrations + cloning (module docstring) for training seed ``seed``; returns the
    settings and measurements (``demo_steps``, ``demo_success_rate``, losses)."""
    cfg = check_pretrain(config)
    factory = TEACHERS[cfg["teacher"]]
    teacher_kwargs = cfg["teacher_kwargs"]
    seeds = [PRETRAIN_SEED_BASE + seed_stride * int(seed) + k for k in range(cfg["episodes"])]
    data = collect_teacher_data(make_env, lambda s: factory(s, **teacher_kwargs), seeds,
                                dart_noise=cfg["dart_noise"], gamma=gamma, noise_seed=int(seed))
    losses = behaviour_clone(model, data, epochs=cfg["epochs"], batch_size=cfg["batch_size"],
                             learning_rate=cfg["learning_rate"], value_weight=cfg["value_weight"])
    return {"settings": cfg, "demo_seeds": seeds, "demo_steps": data["n_steps"],
            "demo_success_rate": data["success_rate"], **losses}
