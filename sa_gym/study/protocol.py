"""User-study protocols: the JSON file, its validation, the counterbalanced condition order and
the seeds of every trial.

A protocol file is one JSON object (:func:`load_protocol`; every error names the key, the
value and the fix)::

    {
      "name": "guided_vs_unguided",             # a label (letters, digits, - _ .)
      "env": "sa_gym/ExcavatorTruckLoading-v0", # a registered sa_gym id
      "env_kwargs": {"n_cycles": 2},            # gym.make arguments (optional)
      "max_episode_steps": null,                # per-trial step limit (default: the id's)
      "conditions": [{"name": "guided", "hints": "learned"}, {"name": "unguided"}],
      "trials_per_condition": 3,
      "practice_trials": 1,                     # per condition, before its trials, not analysed
      "breaks": {"between_conditions_s": 60},   # optional
      "questionnaire": "nasa_tlx",              # or null: after each condition
      "seed": 0,                                # master seed of every trial's seeds
      "hints": {...}, "models": {...},          # how flash cards / recognisers are learned
      "tasks": ["DC", "OI"],                    # indoor only: trial k does tasks[k % len]
      "simulated": {"profile": "novice"},       # the default simulated participant
      "reference": "unguided"                   # the report compares every other condition
    }                                           #   with it (default: the last listed)

Conditions. Excavator: ``hints`` is ``"learned"`` (flash cards from a
:class:`~sa_gym.assist.TaskStructure` learned without labels from expert demonstrations, the
guidance study's pipeline; ``"hints"`` settings: ``demo_variant``, ``n_demos``,
``feature_map``, ``seed``, ``mode``), ``"oracle"`` (the env's ground-truth target pose: an
upper bound) or ``"none"`` (default). Indoor: ``assist`` is ``"none"`` (default),
``"confidence"``, ``"entropy_gated"`` or ``"fixed:A"`` (alpha ``A`` in [0, 1]), each with an
optional ``"+safety"`` (the laser safety layer); ``latency`` is the command latency in seconds
(default 0). A factorial design is written ``"conditions": {"assist": [...], "latency": [...]}``
and expands to every combination, named ``"<assist>@<latency>s"``.

Condition order: a **balanced Latin square** (Williams 1949) over the participant index
(:func:`balanced_latin_square`, :func:`condition_order`). With ``n`` conditions the first row
is ``0, 1, n-1, 2, n-2, ...`` and row ``r`` adds ``r`` modulo ``n``; for even ``n`` these ``n``
rows are the square, for odd ``n`` the square is the ``n`` rows followed by their reverses
(``2n`` rows). Every condition appears equally often at every position, and every ordered
pair of different conditions follows each other equally often (once for even ``n``, twice for
odd ``n``): first-order carry-over effects are balanced. Participant ``i`` gets row
``i mod (number of rows)``; the index is the number that ends the participant id (``P07`` is
7) unless given explicitly (:func:`participant_index`). Complete balance needs a multiple of
the number of rows of participants.

Seeds (:func:`trial_seeds`): trial ``k`` (practice trials are ``"practice"``, analysed trials
``"trial"``) of participant ``i`` uses the env seed and the operator seed
``SeedSequence([seed, "study", i, kind, k])`` (the scheme of
:func:`~sa_gym.data.collect.episode_seeds`). The condition does not enter: trial ``k`` of
every condition starts from the same state with the same (simulated) person's stream, so
conditions are matched within a participant, as the guidance study matches its novices.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "EXCAVATOR_ID",
    "INDOOR_ID",
    "Condition",
    "Protocol",
    "balanced_latin_square",
    "condition_order",
    "load_protocol",
    "parse_protocol",
    "participant_index",
    "trial_plan",
    "trial_seeds",
]

EXCAVATOR_ID = "sa_gym/ExcavatorTruckLoading-v0"
INDOOR_ID = "sa_gym/IndoorTeleop-v0"
_KEYS = {"name", "description", "env", "env_kwargs", "max_episode_steps", "conditions", "trials_per_condition",
         "practice_trials", "breaks", "questionnaire", "seed", "hints", "models", "tasks", "simulated",
         "reference"}
_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.@+:-]*$")
_HINTS = ("learned", "oracle", "none")
_ASSIST_BASE = ("none", "confidence", "entropy_gated")
_HINT_DEFAULTS = {"demo_variant": "two_cycles_30s", "n_demos": 3, "feature_map": "velocity", "seed": 0,
                  "mode": "pose+levers"}
_MODEL_DEFAULTS = {"episodes_per_task": 3, "seed": 0}
_QUESTIONNAIRES = ("nasa_tlx",)


def _err(key: str, value: Any, fix: str) -> ValueError:
    return ValueError(f"protocol {key}={value!r}: {fix}")


def _int(key: str, v: Any, minimum: int) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < minimum:
        raise _err(key, v, f"must be an integer >= {minimum}")
    return int(v)


def _number(key: str, v: Any, minimum: float = 0.0) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < minimum:
        raise _err(key, v, f"must be a finite number >= {minimum:g}")
    return float(v)


@dataclass(frozen=True)
class Condition:
    """One condition of a protocol.

    Attributes:
        name: unique label (used in file names and the report).
        hints: excavator flash cards, ``"learned"``, ``"oracle"`` or ``"none"``.
        assist: indoor assistance policy (``"none"``, ``"confidence"``, ``"entropy_gated"``,
            ``"fixed:A"``, each optionally ``"+safety"``).
        latency: indoor command latency (s).
    """

    name: str
    hints: str = "none"
    assist: str = "none"
    latency: float = 0.0

    @property
    def arbitration(self) -> tuple[str | None, dict[str, Any], bool]:
        """``(policy name or None for no assistance wrapper, policy kwargs, safety layer)``."""
        base, _, safety = self.assist.partition("+")
        if base.startswith("fixed:"):
            return "fixed", {"alpha": float(base.split(":", 1)[1])}, bool(safety)
        if base == "none":
            return ("none" if safety else None), {}, bool(safety)
        return base, {}, bool(safety)


@dataclass(frozen=True)
class Protocol:
    """A validated protocol (module docstring); build it with :func:`parse_protocol` or
    :func:`load_protocol`. ``source`` keeps the JSON object as given (it is stored with every
    participant's results, so a changed protocol is detected on resume)."""

    name: str
    env: str
    conditions: tuple[Condition, ...]
    trials_per_condition: int
    practice_trials: int = 0
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    max_episode_steps: int | None = None
    break_between_conditions_s: float = 0.0
    questionnaire: str | None = None
    seed: int = 0
    hints: dict[str, Any] = field(default_factory=lambda: dict(_HINT_DEFAULTS))
    models: dict[str, Any] = field(default_factory=lambda: dict(_MODEL_DEFAULTS))
    tasks: tuple[str, ...] = ()
    simulated_profile: str = "novice"
    description: str = ""
    reference: str = ""
    source: dict[str, Any] = field(default_factory=dict)

    @property
    def kind(self) -> str:
        """``"excavator"`` or ``"indoor"``."""
        return "excavator" if self.env == EXCAVATOR_ID else "indoor"

    @property
    def condition_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.conditions)

    def condition(self, name: str) -> Condition:
        for c in self.conditions:
            if c.name == name:
                return c
        raise ValueError(f"condition {name!r} is not in the protocol; its conditions: {list(self.condition_names)}")


def _check_assist(key: str, v: Any) -> str:
    if not isinstance(v, str):
        raise _err(key, v, "must be a string such as 'none', 'confidence', 'fixed:0.5' or 'confidence+safety'")
    base, plus, safety = v.partition("+")
    if plus and safety != "safety":
        raise _err(key, v, "the only addition is '+safety' (the laser safety layer), e.g. 'confidence+safety'")
    if base.startswith("fixed:"):
        try:
            a = float(base.split(":", 1)[1])
        except ValueError:
            a = float("nan")
        if not (0.0 <= a <= 1.0):
            raise _err(key, v, "'fixed:A' needs a blending weight A in [0, 1], e.g. 'fixed:0.5'")
    elif base not in _ASSIST_BASE:
        raise _err(key, v, f"choose one of {list(_ASSIST_BASE)} or 'fixed:A' (optionally '+safety')")
    return v


def _expand_conditions(raw: Any, kind: str) -> list[dict[str, Any]]:
    if isinstance(raw, Mapping):
        if kind != "indoor":
            raise _err("conditions", raw, "a factorial {assist: [...], latency: [...]} design is for the indoor env; "
                       "list the excavator conditions, e.g. [{\"name\": \"guided\", \"hints\": \"learned\"}, "
                       "{\"name\": \"unguided\"}]")
        extra = sorted(set(raw) - {"assist", "latency"})
        if extra:
            raise _err(f"conditions.{extra[0]}", raw[extra[0]], "a factorial design has the factors 'assist' and "
                       "'latency' only")
        assists = raw.get("assist", ["none"])
        latencies = raw.get("latency", [0.0])
        for k, v in (("assist", assists), ("latency", latencies)):
            if not isinstance(v, list) or not v:
                raise _err(f"conditions.{k}", v, "must be a non-empty list")
        return [{"name": f"{a}@{_number('conditions.latency', lat):g}s", "assist": a, "latency": lat}
                for a, lat in itertools.product(assists, latencies)]
    if not isinstance(raw, list) or len(raw) < 1:
        raise _err("conditions", raw, "must be a non-empty list of condition objects such as "
                   "{\"name\": \"guided\", \"hints\": \"learned\"}")
    return list(raw)


def parse_protocol(obj: Mapping[str, Any]) -> Protocol:
    """Validate a protocol object (module docstring) and return the :class:`Protocol`.

    Raises:
        ValueError: naming the key, the value and the fix, for any bad entry.
        TypeError: when ``obj`` is not a JSON object (a mapping).
    """
    if not isinstance(obj, Mapping):
        raise TypeError(f"a protocol is a JSON object (a mapping), got {type(obj).__name__}")
    unknown = sorted(set(obj) - _KEYS)
    if unknown:
        raise _err(unknown[0], obj[unknown[0]], f"unknown key; the keys are {sorted(_KEYS)}")
    for key in ("name", "env", "conditions", "trials_per_condition"):
        if key not in obj:
            raise ValueError(f"protocol has no {key!r}: add it (see sa_gym.study.protocol for the format)")
    name = obj["name"]
    if not isinstance(name, str) or not _NAME.match(name):
        raise _err("name", name, "must be a non-empty label of letters, digits and - _ . @ + :")
    env = obj["env"]
    if env not in (EXCAVATOR_ID, INDOOR_ID):
        raise _err("env", env, f"the study runner drives {EXCAVATOR_ID!r} or {INDOOR_ID!r}")
    kind = "excavator" if env == EXCAVATOR_ID else "indoor"
    env_kwargs = obj.get("env_kwargs", {}) or {}
    if not isinstance(env_kwargs, Mapping) or not all(isinstance(k, str) for k in env_kwargs):
        raise _err("env_kwargs", env_kwargs, "must be an object of gym.make keyword arguments")
    mes = obj.get("max_episode_steps")
    mes = None if mes is None else _int("max_episode_steps", mes, 10)
    conditions: list[Condition] = []
    for i, c in enumerate(_expand_conditions(obj["conditions"], kind)):
        key = f"conditions[{i}]"
        if not isinstance(c, Mapping):
            raise _err(key, c, "must be an object such as {\"name\": \"guided\", \"hints\": \"learned\"}")
        allowed = {"name", "hints"} if kind == "excavator" else {"name", "assist", "latency"}
        bad = sorted(set(c) - allowed)
        if bad:
            raise _err(f"{key}.{bad[0]}", c[bad[0]], f"not a {kind} condition setting; use {sorted(allowed)}")
        cname = c.get("name")
        if not isinstance(cname, str) or not _NAME.match(cname):
            raise _err(f"{key}.name", cname, "every condition needs a unique name of letters, digits and - _ . @ + :")
        if kind == "excavator":
            hints = c.get("hints", "none")
            if hints not in _HINTS:
                raise _err(f"{key}.hints", hints, f"choose one of {list(_HINTS)}")
            conditions.append(Condition(cname, hints=hints))
        else:
            conditions.append(Condition(cname, assist=_check_assist(f"{key}.assist", c.get("assist", "none")),
                                        latency=_number(f"{key}.latency", c.get("latency", 0.0))))
    names = [c.name for c in conditions]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise _err("conditions", names, f"condition names must be unique; {dup} repeat")
    trials = _int("trials_per_condition", obj["trials_per_condition"], 1)
    practice = _int("practice_trials", obj.get("practice_trials", 0), 0)
    breaks = obj.get("breaks", {}) or {}
    if not isinstance(breaks, Mapping) or sorted(set(breaks) - {"between_conditions_s"}):
        raise _err("breaks", breaks, "must be an object {\"between_conditions_s\": SECONDS}")
    brk = _number("breaks.between_conditions_s", breaks.get("between_conditions_s", 0.0))
    q = obj.get("questionnaire")
    if q is not None and q not in _QUESTIONNAIRES:
        raise _err("questionnaire", q, f"use null (none) or one of {list(_QUESTIONNAIRES)}")
    seed = _int("seed", obj.get("seed", 0), 0)
    hints = dict(_HINT_DEFAULTS)
    hraw = obj.get("hints", {}) or {}
    if not isinstance(hraw, Mapping) or sorted(set(hraw) - set(_HINT_DEFAULTS)):
        raise _err("hints", hraw, f"must be an object with the keys {sorted(_HINT_DEFAULTS)}")
    hints.update(hraw)
    hints["n_demos"] = _int("hints.n_demos", hints["n_demos"], 1)
    hints["seed"] = _int("hints.seed", hints["seed"], 0)
    if hints["mode"] not in ("pose+levers", "pose"):
        raise _err("hints.mode", hints["mode"], "the flash card must show the target pose: 'pose+levers' or 'pose'")
    if hints["feature_map"] not in ("velocity", "levers", "paper"):
        raise _err("hints.feature_map", hints["feature_map"], "choose 'velocity', 'levers' or 'paper'")
    from sa_gym.operators.excavator import FIG7_VARIANTS

    if hints["demo_variant"] not in FIG7_VARIANTS:
        raise _err("hints.demo_variant", hints["demo_variant"], f"choose one of {sorted(FIG7_VARIANTS)}")
    models = dict(_MODEL_DEFAULTS)
    mraw = obj.get("models", {}) or {}
    if not isinstance(mraw, Mapping) or sorted(set(mraw) - set(_MODEL_DEFAULTS)):
        raise _err("models", mraw, f"must be an object with the keys {sorted(_MODEL_DEFAULTS)}")
    models.update(mraw)
    models["episodes_per_task"] = _int("models.episodes_per_task", models["episodes_per_task"], 1)
    models["seed"] = _int("models.seed", models["seed"], 0)
    tasks = obj.get("tasks")
    if kind == "indoor":
        if tasks is None:
            raise ValueError("protocol has no 'tasks': an indoor protocol lists the task codes of its trials, "
                             "e.g. \"tasks\": [\"DC\", \"OI\"] (trial k does tasks[k % len])")
        if not isinstance(tasks, list) or not tasks or not all(isinstance(t, str) and t for t in tasks):
            raise _err("tasks", tasks, "must be a non-empty list of task codes such as [\"DC\", \"OI\"]")
    elif tasks is not None:
        raise _err("tasks", tasks, "the excavator has one task (truck loading); remove 'tasks'")
    sim = obj.get("simulated", {}) or {}
    if not isinstance(sim, Mapping) or sorted(set(sim) - {"profile"}):
        raise _err("simulated", sim, "must be an object {\"profile\": NAME}")
    profile = sim.get("profile", "novice")
    if not isinstance(profile, str) or not profile:
        raise _err("simulated.profile", profile, "must be a profile name such as 'novice'")
    desc = obj.get("description", "")
    if not isinstance(desc, str):
        raise _err("description", desc, "must be a string")
    reference = obj.get("reference", names[-1])
    if reference not in names:
        raise _err("reference", reference, f"must be one of the condition names {names}")
    return Protocol(name=name, env=env, conditions=tuple(conditions), trials_per_condition=trials,
                    practice_trials=practice, env_kwargs=dict(env_kwargs), max_episode_steps=mes,
                    break_between_conditions_s=brk, questionnaire=q, seed=seed, hints=hints, models=models,
                    tasks=tuple(tasks or ()), simulated_profile=profile, description=desc,
                    reference=reference, source=copy.deepcopy(dict(obj)))


def load_protocol(path: str | os.PathLike) -> Protocol:
    """Read and validate a protocol JSON file (:func:`parse_protocol`). A bare name such as
    ``"guided_vs_unguided"`` finds a bundled protocol (``sa_gym/study/protocols/``)."""
    p = Path(path)
    if not p.exists() and p.suffix == "" and not p.parent.name:
        bundled = Path(__file__).parent / "protocols" / f"{p.name}.json"
        if bundled.exists():
            p = bundled
    if not p.exists():
        names = sorted(q.stem for q in (Path(__file__).parent / "protocols").glob("*.json"))
        raise FileNotFoundError(f"protocol file {str(path)!r} not found (bundled protocols: {names})")
    try:
        obj = json.loads(p.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise ValueError(f"protocol file {str(p)!r} is not valid JSON: {exc}") from exc
    return parse_protocol(obj)


# ------------------------------------------------------------------------------ counterbalancing
def balanced_latin_square(n: int) -> list[list[int]]:
    """The balanced Latin square (Williams design) of ``n`` conditions (module docstring):
    ``n`` rows for even ``n``, ``2n`` rows (the rows and their reverses) for odd ``n``."""
    n = _int("n (conditions)", n, 1)
    first, lo, hi = [0], 1, n - 1
    while len(first) < n:
        first.append(lo)
        lo += 1
        if len(first) < n:
            first.append(hi)
            hi -= 1
    rows = [[(c + r) % n for c in first] for r in range(n)]
    if n % 2 == 1 and n > 1:
        rows += [list(reversed(row)) for row in rows]
    return rows


def participant_index(participant: str, index: int | None = None) -> int:
    """The participant's index: ``index`` if given, else the number that ends the id
    (``"P07"`` -> 7, ``"12"`` -> 12). The id must be a label usable as a folder name."""
    if not isinstance(participant, str) or not _NAME.match(participant):
        raise ValueError(f"participant={participant!r} must be an id of letters, digits and - _ . (e.g. 'P07')")
    if index is not None:
        return _int("participant index", index, 0)
    m = re.search(r"(\d+)$", participant)
    if m is None:
        raise ValueError(f"participant={participant!r} does not end in a number; name participants P01, P02, ... "
                         "or pass the index explicitly (--index N)")
    return int(m.group(1))


def condition_order(protocol: Protocol, index: int) -> tuple[str, ...]:
    """The condition names in the order participant ``index`` does them: row
    ``index mod rows`` of :func:`balanced_latin_square`."""
    rows = balanced_latin_square(len(protocol.conditions))
    return tuple(protocol.conditions[c].name for c in rows[_int("index", index, 0) % len(rows)])


def trial_seeds(protocol: Protocol, index: int, kind: str, k: int) -> tuple[int, int]:
    """``(env seed, operator seed)`` of trial ``k`` of ``kind`` (``"practice"`` or ``"trial"``)
    for participant ``index`` (module docstring)."""
    if kind not in ("practice", "trial"):
        raise ValueError(f"kind={kind!r} must be 'practice' or 'trial'")
    env_seed, op_seed = np.random.SeedSequence(
        [int(protocol.seed), _tag("study"), int(index), _tag(kind), int(k)]).generate_state(2)
    return int(env_seed), int(op_seed)


def _tag(text: str) -> int:
    return int.from_bytes(text.encode("utf-8"), "little")


def trial_plan(protocol: Protocol, index: int) -> list[dict[str, Any]]:
    """Every trial of participant ``index``, in order: per condition (in the counterbalanced
    order) its practice trials then its analysed trials. Each item: ``id`` (the trial's folder
    name, e.g. ``"2-guided-trial1"``), ``condition``, ``position`` (0-based condition
    position), ``kind``, ``k``, ``env_seed``, ``op_seed`` and, indoor, ``task``."""
    plan = []
    for pos, cname in enumerate(condition_order(protocol, index)):
        for kind, n in (("practice", protocol.practice_trials), ("trial", protocol.trials_per_condition)):
            for k in range(n):
                e, o = trial_seeds(protocol, index, kind, k)
                item = {"id": f"{pos + 1}-{cname}-{kind}{k + 1}", "condition": cname, "position": pos,
                        "kind": kind, "k": k, "env_seed": e, "op_seed": o}
                if protocol.kind == "indoor":
                    item["task"] = protocol.tasks[k % len(protocol.tasks)]
                plan.append(item)
    return plan
