"""Run one participant through a protocol: ``sa-gym study run PROTOCOL.json --participant ID``.

Per participant, one folder ``OUT/ID/`` (every file written atomically):

* ``participant.json`` -- who (id, index, simulated profile or person and device), the
  protocol as given, the counterbalanced condition order and the trial plan; a rerun with a
  different protocol or participant kind into the same folder is refused;
* ``<trial id>.npz`` -- the trial's :class:`~sa_gym.data.DemoDataset` (one episode recorded by
  the :class:`~sa_gym.data.DemonstrationRecorder`, outermost, so ``actions`` are the
  participant's commands), metadata ``study`` (protocol, participant, condition, trial,
  seeds) and ``operator`` (simulated profile, or the device of a person);
* ``<trial id>.json`` -- the trial's metrics, written after its dataset: a trial counts as
  finished when this file exists, so a rerun skips finished trials and a crash or Ctrl-C
  mid-trial loses only that trial;
* ``tlx-<position>-<condition>.json`` -- the NASA-TLX ratings after a condition (people only);
* ``<trial id>.interrupted<n>.npz`` -- people only: what was driven of a trial that ended by
  Ctrl-C, a closed window or a crash (the trial is repeated on the rerun);
* ``results.json`` -- every finished trial's metrics in plan order (rewritten after each trial).

Trial ids are ``<position>-<condition>-<kind><k>`` (``1-guided-practice1``,
``1-guided-trial2``); practice trials are recorded too but the report leaves them out.

Metrics per trial. Excavator: :func:`~sa_gym.evaluation.guidance.episode_measures` (the
Fig. 8 measures, with the guidance study's time-out rule: a trial that misses the load target
counts as a failure with completion time = the time limit): completion time, lever actions,
erroneous actions, and the same per cycle. Indoor: ``success``, ``time_s`` (the episode
length: a failed trial counts the whole limit), ``collisions`` (contact onsets), ``contact_s``,
``effort`` (``sum_t |u_t|_1`` of the participant's clipped command, stick units x steps),
``path_m`` and the mean blending weight ``alpha``.

Conditions. Excavator ``hints="learned"``: a :class:`~sa_gym.wrappers.SubgoalHintWrapper`
over a :class:`~sa_gym.assist.TaskStructure` learned without labels from expert
demonstrations (``hints`` settings of the protocol: ``n_demos`` runs of the Fig. 7 variant
``demo_variant`` with master seed ``seed``, segmented online by VGP-NBC with
``DEFAULT_SEGMENTERS[feature_map]`` -- the guidance study's pipeline without its pilot
selection: a study's flash cards are fixed before its first participant). ``"oracle"``: the
env's ground-truth target pose (no wrapper; simulated participants only read it). Indoor: a
:class:`~sa_gym.assist.TaskRecognizer` fitted on expert demonstrations of the protocol's
scenario and tasks (``models``: ``episodes_per_task``, ``seed``), the stack
``Recorder(CommandLatency(AssistanceWrapper(env)))`` as in the assistance evaluation. Learned
models are computed once per study folder and kept in ``OUT/_models/`` (every participant of
a study sees the same cards and the same recogniser).

Participants. Simulated (``simulated=PROFILE``): excavator ``hints="none"``:
:class:`~sa_gym.operators.excavator.ExcavatorNovice`; learned or oracle hints:
:class:`~sa_gym.operators.excavator.GuidedExcavatorNovice` reading ``obs["hint"]`` (oracle:
``info["target_pose"]``); indoor: :func:`~sa_gym.operators.make_operator` with the profile.
They need no pygame, take no breaks and skip the questionnaire (recorded as skipped). A
person (``simulated=None``) drives a :class:`sa_gym.teleop.HumanOperator`
(:func:`human_operator_factory`): at the keyboard or a gamepad in the live window
(:class:`sa_gym.teleop.window.TeleopWindow`, real time at the control rate), with the
protocol's breaks and the NASA-TLX in a pygame window after each condition; with a scripted
device (``script:FILE``) the trials run headless without breaks or questionnaire. Any other
participant: pass ``operator_factory(env, condition, trial) -> Operator``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import pickle
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sa_gym._io import atomic_write, dumps_json, write_json
from sa_gym.study.protocol import (
    Condition,
    Protocol,
    load_protocol,
    participant_index,
    trial_plan,
)
from sa_gym.study.protocol import condition_order as _condition_order
from sa_gym.study.tlx import raw_tlx

__all__ = ["PARTICIPANT_FILE", "RESULTS_FILE", "break_screen", "check_simulated_profile", "human_operator_factory", "learned_models",
           "make_env", "run_participant", "run_trial", "simulated_operator_factory"]

PARTICIPANT_FILE = "participant.json"
RESULTS_FILE = "results.json"
MODELS_DIR = "_models"
OperatorFactory = Callable[[Any, Condition, Mapping[str, Any]], Any]


# ------------------------------------------------------------------------------ models
def _key(obj: Any) -> str:
    return hashlib.sha1(json.dumps(obj, sort_keys=True).encode("utf-8")).hexdigest()[:12]


def _cached(path: Path, build: Callable[[], Any]) -> Any:
    if path.exists():
        with open(path, "rb") as f:
            return pickle.load(f)
    obj = build()
    atomic_write(path, pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL))
    return obj


def learned_models(protocol: Protocol, study_dir: str | os.PathLike | None) -> dict[str, Any]:
    """The learned models the protocol's conditions need, computed once per study folder
    (``study_dir/_models/``, pickles named by a hash of their settings; ``None``: not kept):
    ``{"structure": TaskStructure}`` for learned flash cards, ``{"recognizer":
    TaskRecognizer}`` for indoor assistance."""
    out: dict[str, Any] = {}
    base = None if study_dir is None else Path(study_dir) / MODELS_DIR
    if protocol.kind == "excavator" and any(c.hints == "learned" for c in protocol.conditions):
        h = protocol.hints

        def build_structure():
            from sa_gym.assist import TaskStructure
            from sa_gym.assist.segmentation import DEFAULT_SEGMENTERS
            from sa_gym.data.collect import collect_excavator_demos

            demos = collect_excavator_demos(h["demo_variant"], h["n_demos"], h["seed"])
            return TaskStructure.from_demonstrations(demos, DEFAULT_SEGMENTERS[h["feature_map"]])

        settings = {k: h[k] for k in ("demo_variant", "n_demos", "feature_map", "seed")}
        out["structure"] = (build_structure() if base is None
                            else _cached(base / f"structure-{_key(settings)}.pkl", build_structure))
    if protocol.kind == "indoor" and any(c.arbitration[0] is not None for c in protocol.conditions):
        m = protocol.models
        scenario = protocol.env_kwargs.get("scenario", "office")

        def build_recognizer():
            from sa_gym.assist import TaskRecognizer
            from sa_gym.data.collect import collect_demonstrations

            ds = collect_demonstrations(scenario, list(dict.fromkeys(protocol.tasks)), m["episodes_per_task"],
                                        "expert", m["seed"], progress=False)
            return TaskRecognizer.from_demonstrations(ds, random_state=m["seed"])

        settings = {"scenario": scenario, "tasks": sorted(set(protocol.tasks)), **m}
        out["recognizer"] = (build_recognizer() if base is None
                             else _cached(base / f"recognizer-{_key(settings)}.pkl", build_recognizer))
    return out


# ------------------------------------------------------------------------------ environments
def make_env(protocol: Protocol, condition: Condition, models: Mapping[str, Any], operator_meta: Mapping[str, Any],
             render: bool = False, task: str | None = None):
    """The trial's env stack for ``condition`` with the recorder outermost (module docstring);
    ``render``: made with ``render_mode="rgb_array"`` (the live window's MuJoCo frame; an
    oracle condition then shows :class:`sa_gym.teleop.session.OracleCard`); ``task``: the
    indoor env's task as a constructor argument (the live loop resets without options)."""
    import gymnasium as gym

    import sa_gym  # noqa: F401  (registers the ids)
    from sa_gym.data.collect import EXCAVATOR_GROUND_TRUTH_KEYS
    from sa_gym.data.recorder import DemonstrationRecorder

    kw = dict(protocol.env_kwargs)
    if protocol.max_episode_steps is not None:
        kw["max_episode_steps"] = protocol.max_episode_steps
    if render:
        kw["render_mode"] = "rgb_array"
    if task is not None:
        kw["task"] = task
    env = gym.make(protocol.env, **kw)
    profile = str(operator_meta.get("profile") or operator_meta.get("kind"))
    if protocol.kind == "excavator":
        if condition.hints == "learned":
            from sa_gym.wrappers import SubgoalHintWrapper

            env = SubgoalHintWrapper(env, models["structure"], mode=protocol.hints["mode"])
        elif condition.hints == "oracle" and render:  # a person sees the ground-truth card
            from sa_gym.teleop.session import OracleCard

            env = OracleCard(env)
        return DemonstrationRecorder(env, operator_profile=profile, ground_truth_keys=EXCAVATOR_GROUND_TRUTH_KEYS,
                                     extra_info_keys=("success", "collision", "hint_step", "hint_progress"))
    from sa_gym.wrappers import AssistanceWrapper, CommandLatency

    policy, pkw, safety = condition.arbitration
    if policy is not None:
        from sa_gym.assist.arbitration import make_policy

        env = AssistanceWrapper(env, models["recognizer"], make_policy(policy, **pkw), safety=True if safety else None)
    env = CommandLatency(env, delay_s=float(condition.latency))
    return DemonstrationRecorder(env, operator_profile=profile)


# ------------------------------------------------------------------------------ operators
def check_simulated_profile(protocol: Protocol, profile: str) -> str:
    """``profile`` if it names a simulated participant of the protocol's env, else a
    ``ValueError`` listing the choices."""
    if protocol.kind == "excavator":
        from sa_gym.operators.excavator import NOVICE_PROFILES

        choices = sorted(NOVICE_PROFILES)
    else:
        from sa_gym.operators.profile import PROFILES

        choices = sorted(PROFILES)
    if profile not in choices:
        raise ValueError(f"simulated profile {profile!r} is not a simulated {protocol.kind} participant; "
                         f"choose one of {choices}")
    return profile


def simulated_operator_factory(protocol: Protocol, profile: str) -> OperatorFactory:
    """``factory(env, condition, trial)``: the scripted participant of ``profile`` for the
    condition (module docstring); seeded per trial by the runner."""
    check_simulated_profile(protocol, profile)

    def factory(env, condition: Condition, trial: Mapping[str, Any]):
        if protocol.kind == "excavator":
            from sa_gym.operators.excavator import (
                ExcavatorNovice,
                GuidedExcavatorNovice,
            )

            base = env.unwrapped
            dt, speed = float(base.control_dt), base.hydraulics.max_speed
            if condition.hints == "none":
                return ExcavatorNovice(profile, control_dt=dt, max_speed=speed)
            return GuidedExcavatorNovice(profile, control_dt=dt, max_speed=speed,
                                         oracle_hint=condition.hints == "oracle")
        from sa_gym.operators import make_operator

        return make_operator(env, profile=profile)

    return factory


def human_operator_factory(protocol: Protocol, participant: str, device: str = "keyboard",
                           layout: str = "iso") -> tuple[OperatorFactory, dict[str, Any]]:
    """``(factory, operator metadata)`` for a person at ``device`` (``"keyboard"``,
    ``"gamepad"`` or ``"script:FILE"``, a CSV of timed commands; ``layout`` ``"iso"`` /
    ``"sae"`` for the excavator): a :class:`sa_gym.teleop.HumanOperator` per trial. Keyboard
    and gamepad trials run in the live window (:func:`run_trial` with ``live=True``)."""
    try:
        from sa_gym.teleop import HumanOperator, make_device
    except ImportError as exc:  # pragma: no cover - the teleop layer ships with the package
        raise ImportError("a person in the study needs sa_gym.teleop (HumanOperator and its devices)") from exc
    if not isinstance(device, str) or not (device in ("keyboard", "gamepad") or device.startswith("script:")):
        raise ValueError(f"device={device!r}: use 'keyboard', 'gamepad' or 'script:FILE' (a CSV t,u0,u1,...)")
    exc_layout = layout if protocol.kind == "excavator" else None
    if exc_layout is not None and exc_layout not in ("iso", "sae"):
        raise ValueError(f"layout={layout!r}: the excavator's control patterns are 'iso' and 'sae'")
    dev = make_device(device, action_dim=4 if protocol.kind == "excavator" else 3, layout=exc_layout)

    def factory(env, condition: Condition, trial: Mapping[str, Any]):
        return HumanOperator(dev, participant, dt=float(env.unwrapped.dt))

    meta = {"kind": "human", "device": device.split(":", 1)[0], "layout": exc_layout,
            "live": device in ("keyboard", "gamepad")}
    if device.startswith("script:"):
        meta["script"] = device.split(":", 1)[1]
    return factory, meta


# ------------------------------------------------------------------------------ one trial
class _OnReset:
    """``env`` with ``callback(obs)`` after every ``reset`` (the live loop resets by itself)."""

    def __init__(self, env, callback):
        self.env, self._callback = env, callback

    def __getattr__(self, name):
        return getattr(self.env, name)

    def reset(self, **kwargs):
        obs, info = self.env.reset(**kwargs)
        self._callback(obs)
        return obs, info


def _excavator_metrics(env, end) -> dict[str, Any]:
    from sa_gym.evaluation.guidance import episode_measures

    limit = env.spec.max_episode_steps if env.spec is not None else None
    if limit is None:
        raise ValueError("the excavator env has no TimeLimit; set max_episode_steps in the protocol")
    base = env.unwrapped
    dt = float(base.control_dt)
    info = end.info
    out = episode_measures(info["counters"], bool(info.get("success", False)), limit * dt, int(base.n_cycles))
    out["steps"] = int(end.steps)
    out["time_limit_s"] = float(limit * dt)
    return out


def run_trial(protocol: Protocol, condition: Condition, trial: Mapping[str, Any], operator_factory: OperatorFactory,
              models: Mapping[str, Any], metadata: Mapping[str, Any], *, live: bool = False,
              keep_interrupted: str | os.PathLike | None = None):
    """One trial: ``(DemoDataset of its episode, metrics dict)`` (module docstring).

    ``live``: a person drives in the live window (:class:`sa_gym.teleop.window.TeleopWindow`)
    through the teleop session loop (:func:`sa_gym.teleop.session.run_session`: real time at
    the env's control rate, P pauses, R restarts the trial -- the restarted attempt stays in
    the dataset, marked interrupted, and the metrics are the last attempt's); Esc or closing
    the window raises ``KeyboardInterrupt``. An oracle card is shown with
    :class:`sa_gym.teleop.session.OracleCard`.

    ``keep_interrupted``: a path where the steps driven so far are saved (a ``DemoDataset``
    whose episode has ``metadata["interrupted"] = True``) when the trial ends by an exception
    (Ctrl-C, a closed window, a crash); the exception is raised again. The trial itself stays
    unfinished (a rerun repeats it): nothing a person drove is lost.
    """
    from types import SimpleNamespace

    from sa_gym.operators.base import play_episode

    env = make_env(protocol, condition, models, metadata.get("operator", {}), render=live,
                   task=trial.get("task") if live else None)
    window = None
    acc: dict[str, Any] = {}
    last: dict[str, Any] = {"info": {}, "steps": 0}
    annotation = {"participant": metadata["study"]["participant"], "condition": condition.name, "trial": trial["id"],
                  "operator_seed": int(trial["op_seed"])}

    def start(obs):
        acc.update(collisions=0, contact=0, effort=0.0, path=0.0, alpha=0.0, success=False, prev=False,
                   p=np.asarray(obs["pose"][:2], dtype=np.float64) if protocol.kind == "indoor" else None)

    def measure(action, obs, reward, terminated, truncated, info):
        last["info"] = info
        last["steps"] += 1
        if protocol.kind != "indoor":
            return
        acc["effort"] += float(np.abs(np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)).sum())
        q = np.asarray(obs["pose"][:2], dtype=np.float64)
        acc["path"] += float(np.hypot(*(q - acc["p"])))
        acc["p"] = q
        c = bool(info.get("collision", False))
        acc["contact"] += int(c)
        acc["collisions"] += int(c and not acc["prev"])
        acc["prev"] = c
        acc["alpha"] += float(info.get("alpha", 0.0))
        acc["success"] = acc["success"] or bool(info.get("success", False))

    try:
        op = operator_factory(env, condition, trial)
        if live:
            from sa_gym.teleop.session import run_session
            from sa_gym.teleop.window import TeleopWindow

            structure = models.get("structure") if condition.hints == "learned" else None
            try:
                window = TeleopWindow(env, title=f"sa-gym study: {annotation['participant']} {trial['id']}",
                                      n_steps=None if structure is None else int(structure.n_steps))
            except RuntimeError as exc:  # no display: a setup error, named with its fixes
                raise ValueError(f"{exc}; or drive from a file with --device script:FILE") from exc

            def on_reset(obs):  # a new attempt (the first, or after R)
                env.annotate(**annotation)
                last["steps"] = 0
                start(obs)

            session = run_session(_OnReset(env, on_reset), op, window=window, episodes=1,
                                  seed=int(trial["env_seed"]), metadata=dict(metadata), on_step=measure)
            if session.quit or not last["steps"]:
                raise KeyboardInterrupt("the participant quit the trial (Esc or closed window)")
            end = SimpleNamespace(info=last["info"], steps=last["steps"])
        else:
            options = {"task": trial["task"]} if protocol.kind == "indoor" else None
            obs, info = env.reset(seed=int(trial["env_seed"]), options=options)
            op.reset(seed=int(trial["op_seed"]))
            if hasattr(op, "feed") and hasattr(op, "metadata"):  # a HumanOperator: its provenance
                from sa_gym.teleop import record_metadata

                record_metadata(env, op)
            env.annotate(**annotation)
            start(obs)
            end = play_episode(env, op, obs, info, on_step=measure)
        if protocol.kind == "excavator":
            metrics = _excavator_metrics(env, end)
        else:
            dt = float(env.unwrapped.dt)
            metrics = {"success": bool(acc["success"]), "time_s": end.steps * dt,
                       "collisions": int(acc["collisions"]), "contact_s": acc["contact"] * dt,
                       "effort": acc["effort"], "path_m": acc["path"], "alpha": acc["alpha"] / max(end.steps, 1),
                       "steps": int(end.steps)}
        metrics["physics_error"] = end.info.get("physics_error")
        if live:
            metrics["missed_deadlines"] = int(session.missed)
            metrics["frame_ms"] = session.timing.get("frame", {}).get("mean_ms")
        dataset = env.dataset(dict(metadata))
    except BaseException:
        if keep_interrupted is not None:
            env.close()  # closes the episode in progress as interrupted
            partial = env.dataset(dict(metadata))
            if len(partial):
                partial.save(keep_interrupted)
        raise
    finally:
        if window is not None:
            window.close()
        env.close()
    return dataset, metrics


# ------------------------------------------------------------------------------ one participant
def _identity(protocol: Protocol, participant: str, index: int, operator: Mapping[str, Any]) -> dict[str, Any]:
    return {"participant": participant, "index": int(index), "protocol": protocol.source, "operator": dict(operator)}


def _check_resume(folder: Path, identity: Mapping[str, Any]) -> None:
    path = folder / PARTICIPANT_FILE
    if not path.exists():
        return
    old = json.loads(path.read_text(encoding="utf-8"))
    for key in ("participant", "index", "protocol", "operator"):
        if json.loads(json.dumps(old.get(key))) != json.loads(json.dumps(identity[key])):
            raise ValueError(f"{folder} holds participant {old.get('participant')!r} run with a different {key} "
                             f"({old.get(key)!r}, now {identity[key]!r}); use another --out folder or another "
                             "participant id, or delete the folder to start this participant again")


def _read_trial(folder: Path, trial_id: str) -> dict[str, Any] | None:
    js, npz = folder / f"{trial_id}.json", folder / f"{trial_id}.npz"
    if js.exists() and npz.exists():
        rec = json.loads(js.read_text(encoding="utf-8"))
        rec.pop("wall_s", None)
        return rec
    return None


def break_screen(seconds: float, message: str, size: tuple[int, int] = (640, 240)) -> None:
    """A break between conditions for a person: a pygame window counting ``seconds`` down
    (closing it ends the break early)."""
    from sa_gym.teleop.window import import_pygame

    pg = import_pygame()
    pg.display.init()
    pg.font.init()
    screen = pg.display.set_mode(size)
    pg.display.set_caption("sa-gym study: break")
    font = pg.font.Font(None, 32)
    end = time.perf_counter() + float(seconds)
    try:
        while (left := end - time.perf_counter()) > 0:
            if any(ev.type == pg.QUIT for ev in pg.event.get()):
                return
            screen.fill((245, 245, 245))
            for i, text in enumerate((f"Break {message}", f"{math.ceil(left):.0f} s left")):
                screen.blit(font.render(text, True, (20, 20, 20)), (40, 70 + 50 * i))
            pg.display.flip()
            time.sleep(min(0.1, max(left, 0.0)))
    finally:
        pg.display.quit()


def run_participant(
    protocol: Protocol | str | os.PathLike,
    participant: str,
    out_dir: str | os.PathLike = "study",
    *,
    simulated: str | bool | None = None,
    index: int | None = None,
    operator_factory: OperatorFactory | None = None,
    operator_meta: Mapping[str, Any] | None = None,
    questionnaire: Callable[[str], Mapping[str, Any] | None] | None = None,
    pause: Callable[[float, str], None] | None = None,
    device: str | None = None,
    layout: str = "iso",
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) ``participant`` through ``protocol`` into ``out_dir/participant/``.

    Args:
        protocol: a :class:`~sa_gym.study.protocol.Protocol`, a protocol file or a bundled name.
        participant: the id (also the folder name), e.g. ``"P07"``.
        out_dir: the study folder (all participants of a study go here; ``sa-gym study
            report`` reads it).
        simulated: a simulated participant's profile name (``True``: the protocol's
            ``simulated.profile``); ``None``: a person (needs ``sa_gym.teleop``) unless
            ``operator_factory`` is given.
        index: the participant index of the counterbalancing (default: the number ending the id).
        operator_factory: ``f(env, condition, trial) -> Operator`` for any other participant.
        operator_meta: what to record about that participant's operator (``kind``, ``device``...).
        questionnaire: ``f(condition name) -> ratings or None`` asked after each condition
            when the protocol has one (people: the NASA-TLX window by default).
        pause: ``f(seconds, message)`` for the breaks between conditions (people:
            :func:`break_screen`, a countdown window).
        device: a person's device (``keyboard``, ``gamepad``, ``script:FILE``; default keyboard).
        layout: the excavator control pattern of a person's device (``iso`` or ``sae``).
        progress: a tqdm progress bar over the trials.

    Returns:
        the ``results.json`` dict: ``participant``, ``index``, ``order``, ``operator``,
        ``trials`` (plan order, each with its metrics), ``questionnaire`` and ``complete``.
    """
    from tqdm.auto import tqdm

    from sa_gym._lock import lock_directory

    proto = protocol if isinstance(protocol, Protocol) else load_protocol(protocol)
    idx = participant_index(participant, index)
    if simulated is not None and simulated is not False:
        profile = proto.simulated_profile if simulated is True else str(simulated)
        operator_factory = simulated_operator_factory(proto, profile)
        op_meta: dict[str, Any] = {"kind": "simulated", "profile": profile}
    elif operator_factory is not None:
        op_meta = dict(operator_meta or {"kind": "custom"})
    else:
        operator_factory, op_meta = human_operator_factory(proto, participant, device or "keyboard", layout)
    is_person = op_meta.get("kind") == "human"
    live = bool(op_meta.get("live", False))
    asks = proto.questionnaire is not None and (live or questionnaire is not None)
    folder = Path(out_dir) / participant
    identity = _identity(proto, participant, idx, op_meta)
    plan = trial_plan(proto, idx)
    order = list(_condition_order(proto, idx))
    folder.mkdir(parents=True, exist_ok=True)
    with lock_directory(folder):
        _check_resume(folder, identity)
        q_note = (None if proto.questionnaire is None else f"{proto.questionnaire} after each condition" if asks
                  else "skipped (simulated participant)" if not is_person else "skipped (scripted device, no window)")
        write_json(folder / PARTICIPANT_FILE, {**identity, "order": order, "plan": plan,
                                               "questionnaire": q_note})
        models = learned_models(proto, out_dir)
        done = {t["id"]: r for t in plan if (r := _read_trial(folder, t["id"])) is not None}
        results: dict[str, Any] = {"participant": participant, "index": idx, "protocol_name": proto.name,
                                   "env": proto.env, "order": order, "operator": op_meta, "questionnaire_note": q_note}
        bar = tqdm(total=len(plan), initial=len(done), desc=f"study {participant}", unit="trial",
                   disable=not progress)
        tlx: dict[str, Any] = {}
        try:
            for pos, cname in enumerate(order):
                cond = proto.condition(cname)
                trials = [t for t in plan if t["condition"] == cname]
                if pos > 0 and proto.break_between_conditions_s > 0 and live and \
                        any(t["id"] not in done for t in trials):
                    (pause or break_screen)(proto.break_between_conditions_s, f"before condition {pos + 1}")
                for t in trials:
                    if t["id"] in done:
                        continue
                    meta = {"study": {"protocol": proto.name, "participant": participant, "index": idx,
                                      "condition": cname, "trial": t["id"], "kind": t["kind"], "k": t["k"],
                                      "position": pos, "env_seed": t["env_seed"], "op_seed": t["op_seed"],
                                      **({"task": t["task"]} if "task" in t else {})},
                            "operator": op_meta}
                    t0 = time.perf_counter()
                    keep = None
                    if is_person:  # a person's interrupted trial is kept beside the plan (numbered)
                        n = len(list(folder.glob(f"{t['id']}.interrupted*.npz")))
                        keep = folder / f"{t['id']}.interrupted{n + 1}.npz"
                    ds, metrics = run_trial(proto, cond, t, operator_factory, models, meta, live=live,
                                            keep_interrupted=keep)
                    ds.save(folder / f"{t['id']}.npz")
                    record = json.loads(dumps_json({**t, "metrics": metrics}))  # as a rerun reads it back
                    write_json(folder / f"{t['id']}.json", {**record, "wall_s": time.perf_counter() - t0})
                    done[t["id"]] = record
                    _write_results(folder, results, plan, done, tlx)
                    bar.update(1)
                if asks:
                    tlx[cname] = _ask(folder, pos, cname, questionnaire, done, plan)
        finally:
            bar.close()
        return _write_results(folder, results, plan, done, tlx)


def _ask(folder: Path, pos: int, cname: str, questionnaire, done, plan) -> dict[str, Any]:
    path = folder / f"tlx-{pos + 1}-{cname}.json"
    if path.exists():
        return json.loads(path.read_text(encoding="utf-8"))
    if questionnaire is None:  # pragma: no cover - a person with the pygame window
        from sa_gym.study.tlx import ask_tlx_pygame

        def questionnaire(name):
            return ask_tlx_pygame(title=f"NASA-TLX: condition {name}")
    ratings = questionnaire(cname)
    rec = {"condition": cname, "position": pos + 1, "ratings": None if ratings is None else dict(ratings),
           "raw_tlx": None if ratings is None else raw_tlx(ratings)}
    write_json(path, rec)
    return rec


def _write_results(folder: Path, results: dict[str, Any], plan, done, tlx) -> dict[str, Any]:
    for p in folder.glob("tlx-*.json"):
        r = json.loads(p.read_text(encoding="utf-8"))
        tlx.setdefault(r["condition"], r)
    out = {**results, "trials": [done[t["id"]] for t in plan if t["id"] in done],
           "questionnaire": {k: tlx[k] for k in sorted(tlx)}, "complete": all(t["id"] in done for t in plan)}
    write_json(folder / RESULTS_FILE, out)
    return out
