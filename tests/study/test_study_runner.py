"""The study runner on tiny protocols (150-step excavator trials): a simulated study end to end
(datasets, metrics, report), determinism, resumability after a crash mid-trial, refused
resumes, a person with a scripted device (HumanOperator) and the questionnaire hook, and an
indoor assistance x latency protocol."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from sa_gym.data import DemoDataset
from sa_gym.study import parse_protocol, run_participant, study_report
from sa_gym.study import runner as runner_mod

TINY = {"name": "tiny", "env": "sa_gym/ExcavatorTruckLoading-v0", "max_episode_steps": 150,
        "conditions": [{"name": "guided", "hints": "learned"}, {"name": "unguided"}],
        "trials_per_condition": 2, "practice_trials": 1, "questionnaire": "nasa_tlx", "hints": {"n_demos": 1}}


@pytest.fixture(scope="module")
def proto():
    return parse_protocol(TINY)


@pytest.fixture(scope="module")
def ref(tmp_path_factory, proto):
    """P01 and P02 run without interruption (the learned cards are kept in _models/)."""
    d = tmp_path_factory.mktemp("study")
    res = {pid: run_participant(proto, pid, d, simulated="novice", progress=False) for pid in ("P01", "P02")}
    return d, res


def _fresh(tmp_path, ref_dir):
    shutil.copytree(ref_dir / "_models", tmp_path / "_models")  # the same learned cards
    return tmp_path


def test_simulated_study_end_to_end(ref, proto):
    d, res = ref
    r1, r2 = res["P01"], res["P02"]
    assert r1["order"] == ["unguided", "guided"] and r2["order"] == ["guided", "unguided"]
    assert r1["complete"] and [t["id"] for t in r1["trials"]] == [
        "1-unguided-practice1", "1-unguided-trial1", "1-unguided-trial2",
        "2-guided-practice1", "2-guided-trial1", "2-guided-trial2"]
    for t in r1["trials"]:
        m = t["metrics"]
        assert set(m) >= {"completion_time", "n_actions", "n_errors", "per_cycle", "success"}
        assert m["steps"] == 150 and m["completion_time"] == m["time_limit_s"] == 15.0  # time-out rule
        assert len(m["per_cycle"]["n_errors"]) == 2
        ds = DemoDataset.load(d / "P01" / f"{t['id']}.npz")
        assert len(ds) == 1 and ds.metadata["study"]["trial"] == t["id"]
        assert ds.metadata["operator"] == {"kind": "simulated", "profile": "novice"}
        ep = ds[0]
        assert ep.actions.shape == (150, 4) and ep.seed == t["env_seed"]
        assert ("hint" in ep.observations) == (t["condition"] == "guided")
        assert ep.metadata["condition"] == t["condition"]
    part = json.loads((d / "P01" / "participant.json").read_text(encoding="utf-8"))
    assert part["questionnaire"] == "skipped (simulated participant)" and part["protocol"] == TINY
    assert not list((d / "P01").glob("tlx-*"))
    rep = study_report(d, figures=False)
    assert rep["participants"] == ["P01", "P02"]
    assert rep["values"]["guided"]["n_actions"] == [
        np.mean([t["metrics"]["n_actions"] for t in r["trials"] if t["condition"] == "guided" and t["kind"] == "trial"])
        for r in (r1, r2)]
    assert rep["stats"]["guided_vs_unguided"]["n_actions"]["wilcoxon"]["n_pairs"] == 2


def test_same_protocol_and_participant_same_results(ref, proto, tmp_path):
    d, res = ref
    again = run_participant(proto, "P01", _fresh(tmp_path, d), simulated="novice", progress=False)
    assert again == res["P01"]
    for t in again["trials"]:
        assert (tmp_path / "P01" / f"{t['id']}.npz").read_bytes() == (d / "P01" / f"{t['id']}.npz").read_bytes()


def test_crash_mid_trial_loses_only_that_trial(ref, proto, tmp_path, monkeypatch):
    d, res = ref
    out = _fresh(tmp_path, d)
    real = runner_mod.simulated_operator_factory
    made = []

    def crashing(protocol, profile):
        inner = real(protocol, profile)

        def factory(env, condition, trial):
            op = inner(env, condition, trial)
            made.append(trial["id"])
            if len(made) == 3:  # the third trial crashes after 40 steps
                act, n = op.act, [0]

                def act_then_crash(obs, info):
                    n[0] += 1
                    if n[0] > 40:
                        raise RuntimeError("simulated crash")
                    return act(obs, info)
                op.act = act_then_crash
            return op
        return factory

    monkeypatch.setattr(runner_mod, "simulated_operator_factory", crashing)
    with pytest.raises(RuntimeError, match="simulated crash"):
        run_participant(proto, "P01", out, simulated="novice", progress=False)
    assert sorted(p.stem for p in (out / "P01").glob("[0-9]*.json")) == made[:2]
    assert not (out / "P01" / f"{made[2]}.npz").exists()
    partial = json.loads((out / "P01" / "results.json").read_text(encoding="utf-8"))
    assert not partial["complete"] and len(partial["trials"]) == 2
    monkeypatch.setattr(runner_mod, "simulated_operator_factory", real)
    made.clear()
    resumed = run_participant(proto, "P01", out, simulated="novice", progress=False)
    assert resumed == res["P01"]  # the same results as the uninterrupted run
    for t in resumed["trials"]:
        assert (out / "P01" / f"{t['id']}.npz").read_bytes() == (d / "P01" / f"{t['id']}.npz").read_bytes()


def test_resume_with_another_protocol_or_participant_is_refused(ref, proto):
    d, _ = ref
    with pytest.raises(ValueError, match=r"different protocol .*use another --out folder"):
        run_participant(parse_protocol({**TINY, "trials_per_condition": 3}), "P01", d, simulated="novice",
                        progress=False)
    with pytest.raises(ValueError, match="different operator"):
        run_participant(proto, "P01", d, simulated="beginner", progress=False)
    with pytest.raises(ValueError, match=r"simulated profile 'expert' is not a simulated excavator participant; "
                                         r"choose one of \['beginner', 'novice', 'trained'\]"):
        run_participant(proto, "P03", d, simulated="expert", progress=False)


def test_person_with_a_scripted_device_and_the_questionnaire(ref, tmp_path):
    from sa_gym.teleop import save_script

    d, _ = ref
    out = _fresh(tmp_path, d)
    script = tmp_path / "levers.csv"
    commands = np.array([[0.5, 0.0, 0.0, 0.0], [0.0, 1.0, -0.5, 0.0], [0.0, 0.0, 0.0, 1.0]])
    save_script(script, [0.0, 3.0, 8.0], commands)
    proto = parse_protocol({**TINY, "practice_trials": 0, "trials_per_condition": 1})
    asked = []

    def tlx(condition):
        asked.append(condition)
        return {k: 50 for k in ("mental", "physical", "temporal", "performance", "effort", "frustration")}

    res = run_participant(proto, "P01", out, device=f"script:{script}", questionnaire=tlx, progress=False)
    assert res["operator"]["kind"] == "human" and res["operator"]["device"] == "script"
    assert asked == ["unguided", "guided"]
    assert res["questionnaire"]["guided"]["raw_tlx"] == 50.0
    assert (out / "P01" / "tlx-2-guided.json").exists()
    ep = DemoDataset.load(out / "P01" / "1-unguided-trial1.npz")[0]
    assert ep.operator_profile == "human" and ep.metadata["operator"] == "human"
    t = np.arange(ep.n_steps) * 0.1
    expected = commands[np.searchsorted([0.0, 3.0, 8.0], t + 1e-9, side="right") - 1]
    np.testing.assert_array_equal(ep.actions, expected.astype(np.float32))
    # a rerun asks nobody again: every trial and questionnaire is done
    asked.clear()
    assert run_participant(proto, "P01", out, device=f"script:{script}", questionnaire=tlx,
                           progress=False) == res
    assert asked == []
    with pytest.raises(ValueError, match="device='mouse': use 'keyboard', 'gamepad' or 'script:FILE'"):
        run_participant(proto, "P02", out, device="mouse", progress=False)


def test_indoor_assistance_latency_protocol(tmp_path):
    proto = parse_protocol({"name": "tiny-indoor", "env": "sa_gym/IndoorTeleop-v0", "max_episode_steps": 60,
                            "tasks": ["DC"], "conditions": {"assist": ["none", "fixed:0.5"], "latency": [0.2]},
                            "trials_per_condition": 1, "models": {"episodes_per_task": 2}})
    res = run_participant(proto, "P00", tmp_path, simulated="novice", progress=False)
    by = {t["condition"]: t["metrics"] for t in res["trials"]}
    assert set(by) == {"none@0.2s", "fixed:0.5@0.2s"}
    assert by["none@0.2s"]["alpha"] == 0.0 and by["fixed:0.5@0.2s"]["alpha"] == pytest.approx(0.5)
    for m in by.values():
        assert set(m) >= {"success", "time_s", "collisions", "effort", "path_m"} and m["effort"] > 0
    assert len(list((tmp_path / "_models").glob("recognizer-*.pkl"))) == 1
    ep = DemoDataset.load(tmp_path / "P00" / "1-none@0.2s-trial1.npz")[0]
    assert ep.task == "DC"


def test_a_persons_interrupted_trial_is_kept_and_repeated(ref, tmp_path, monkeypatch):
    from sa_gym.teleop import HumanOperator, save_script

    d, _ = ref
    out = _fresh(tmp_path, d)
    script = tmp_path / "levers.csv"
    save_script(script, [0.0], np.array([[0.0, 1.0, 0.0, 0.0]]))
    proto = parse_protocol({**TINY, "practice_trials": 0, "trials_per_condition": 1, "questionnaire": None})
    real_act, calls = HumanOperator.act, [0]

    def act(self, obs, info):
        calls[0] += 1
        if calls[0] == 150 + 30:  # 30 steps into the second trial: Ctrl-C
            raise KeyboardInterrupt
        return real_act(self, obs, info)

    monkeypatch.setattr(HumanOperator, "act", act)
    with pytest.raises(KeyboardInterrupt):
        run_participant(proto, "P01", out, device=f"script:{script}", progress=False)
    kept = DemoDataset.load(out / "P01" / "2-guided-trial1.interrupted1.npz")
    assert kept[0].n_steps == 29 and kept[0].metadata["interrupted"] is True
    assert kept[0].metadata["operator"] == "human" and not (out / "P01" / "2-guided-trial1.json").exists()
    monkeypatch.setattr(HumanOperator, "act", real_act)
    res = run_participant(proto, "P01", out, device=f"script:{script}", progress=False)
    assert res["complete"] and DemoDataset.load(out / "P01" / "2-guided-trial1.npz")[0].n_steps == 150


def test_a_person_at_the_keyboard_in_the_live_window(tmp_path, monkeypatch):
    pygame = pytest.importorskip("pygame")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    proto = parse_protocol({"name": "live", "env": "sa_gym/ExcavatorTruckLoading-v0", "max_episode_steps": 10,
                            "conditions": [{"name": "oracle", "hints": "oracle"}, {"name": "unguided"}],
                            "trials_per_condition": 1, "questionnaire": "nasa_tlx",
                            "breaks": {"between_conditions_s": 30}})
    pygame.display.init()
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_w, mod=0, unicode="w", scancode=26))
    breaks, asked = [], []
    res = run_participant(proto, "P01", tmp_path, device="keyboard", pause=lambda s, m: breaks.append(s),
                          questionnaire=lambda c: asked.append(c) or {k: 25 for k in (
                              "mental", "physical", "temporal", "performance", "effort", "frustration")},
                          progress=False)
    assert res["operator"] == {"kind": "human", "device": "keyboard", "layout": "iso", "live": True}
    assert breaks == [30.0] and asked == ["unguided", "oracle"]
    first = DemoDataset.load(tmp_path / "P01" / "1-unguided-trial1.npz")[0]
    assert first.metadata["device"] == "keyboard" and first.metadata["trial"] == "1-unguided-trial1"
    assert first.n_steps == 10 and np.any(first.actions != 0)  # the held key moved a lever
    for t in res["trials"]:
        assert t["metrics"]["steps"] == 10 and isinstance(t["metrics"]["missed_deadlines"], int)
    # Esc quits: the trial is not finished, a rerun starts it again
    pygame.display.init()
    pygame.event.post(pygame.event.Event(pygame.KEYDOWN, key=pygame.K_ESCAPE, mod=0, unicode="", scancode=41))
    with pytest.raises(KeyboardInterrupt):
        run_participant(proto, "P02", tmp_path, device="keyboard", pause=lambda s, m: None,
                        questionnaire=lambda c: None, progress=False)
    assert not list((tmp_path / "P02").glob("*-trial1.json"))


def test_break_screen_counts_down_headless(monkeypatch):
    pytest.importorskip("pygame")
    import time

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    t0 = time.perf_counter()
    runner_mod.break_screen(0.3, "before condition 2")
    assert time.perf_counter() - t0 >= 0.3
