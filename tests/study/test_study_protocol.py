"""Study protocols: the balanced Latin square's counterbalancing properties, the condition order
over participant indices, the trial plan and seeds, and every validation error (naming the key,
the value and the fix)."""

from __future__ import annotations

import copy
import itertools
import json

import pytest

from sa_gym.study import (
    balanced_latin_square,
    condition_order,
    load_protocol,
    parse_protocol,
    participant_index,
    trial_plan,
)

EXC = {"name": "t", "env": "sa_gym/ExcavatorTruckLoading-v0",
       "conditions": [{"name": "guided", "hints": "learned"}, {"name": "unguided"}], "trials_per_condition": 2}
IND = {"name": "i", "env": "sa_gym/IndoorTeleop-v0", "tasks": ["DC"],
       "conditions": {"assist": ["none", "confidence"], "latency": [0, 0.3]}, "trials_per_condition": 1}


@pytest.mark.parametrize("n", range(1, 9))
def test_latin_square_counterbalances_positions_and_carry_over(n):
    rows = balanced_latin_square(n)
    assert len(rows) == (n if n % 2 == 0 or n == 1 else 2 * n)
    for row in rows:
        assert sorted(row) == list(range(n))  # each participant does every condition once
    for pos in range(n):  # every condition equally often at every position
        counts = [sum(row[pos] == c for row in rows) for c in range(n)]
        assert len(set(counts)) == 1, (pos, counts)
    pairs = {}  # every ordered pair of different conditions is adjacent equally often
    for row in rows:
        for a, b in zip(row, row[1:]):
            pairs[(a, b)] = pairs.get((a, b), 0) + 1
    if n > 1:
        assert set(pairs) == {(a, b) for a, b in itertools.permutations(range(n), 2)}
        assert set(pairs.values()) == {1 if n % 2 == 0 else 2}


def test_latin_square_rule():
    # first row 0, 1, n-1, 2, n-2, ...; row r adds r mod n
    assert balanced_latin_square(4) == [[0, 1, 3, 2], [1, 2, 0, 3], [2, 3, 1, 0], [3, 0, 2, 1]]
    assert balanced_latin_square(3) == [[0, 1, 2], [1, 2, 0], [2, 0, 1], [2, 1, 0], [0, 2, 1], [1, 0, 2]]


def test_condition_order_cycles_over_participants():
    p = parse_protocol(EXC)
    assert condition_order(p, 0) == ("guided", "unguided")
    assert condition_order(p, 1) == ("unguided", "guided")
    assert condition_order(p, 2) == condition_order(p, 0)
    q = parse_protocol(IND)  # four conditions: four rows, then again
    orders = [condition_order(q, i) for i in range(8)]
    assert orders[:4] == orders[4:] and len(set(orders[:4])) == 4
    assert [o[0] for o in orders[:4]] == list(q.condition_names)


def test_participant_index():
    assert participant_index("P07") == 7
    assert participant_index("12") == 12
    assert participant_index("alice", index=3) == 3
    with pytest.raises(ValueError, match="does not end in a number.*--index"):
        participant_index("alice")
    with pytest.raises(ValueError, match="participant='a b'"):
        participant_index("a b")


def test_factorial_conditions_and_defaults():
    q = parse_protocol(IND)
    assert q.condition_names == ("none@0s", "none@0.3s", "confidence@0s", "confidence@0.3s")
    assert q.condition("confidence@0.3s").latency == 0.3
    assert q.reference == "confidence@0.3s"  # the last listed
    assert q.condition("none@0s").arbitration == (None, {}, False)
    assert parse_protocol({**IND, "conditions": [{"name": "f", "assist": "fixed:0.5+safety"}]}
                          ).condition("f").arbitration == ("fixed", {"alpha": 0.5}, True)
    p = parse_protocol(EXC)
    assert p.kind == "excavator" and p.practice_trials == 0 and p.hints["feature_map"] == "velocity"


def test_trial_plan_matches_conditions_within_a_participant():
    p = parse_protocol({**EXC, "practice_trials": 1})
    plan = trial_plan(p, 3)
    assert [t["id"] for t in plan] == ["1-unguided-practice1", "1-unguided-trial1", "1-unguided-trial2",
                                       "2-guided-practice1", "2-guided-trial1", "2-guided-trial2"]
    seeds = {(t["condition"], t["kind"], t["k"]): (t["env_seed"], t["op_seed"]) for t in plan}
    # trial k of every condition: the same env and operator seeds (matched conditions)
    for kind, k in (("practice", 0), ("trial", 0), ("trial", 1)):
        assert seeds[("guided", kind, k)] == seeds[("unguided", kind, k)]
    assert seeds[("guided", "trial", 0)] != seeds[("guided", "trial", 1)] != seeds[("guided", "practice", 0)]
    # other participants, other seeds; same participant, same plan
    assert trial_plan(p, 4)[1]["env_seed"] != plan[1]["env_seed"]
    assert trial_plan(p, 3) == plan
    q = parse_protocol({**IND, "tasks": ["DC", "OI"], "trials_per_condition": 3})
    assert [t["task"] for t in trial_plan(q, 0)[:3]] == ["DC", "OI", "DC"]


def _with(base, path, value):
    obj = copy.deepcopy(base)
    target = obj
    for k in path[:-1]:
        target = target[k]
    if value is _DELETE:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return obj


_DELETE = object()


@pytest.mark.parametrize("base, path, value, match", [
    (EXC, ("env",), "CartPole-v1", r"env='CartPole-v1'.*drives"),
    (EXC, ("trials_per_condition",), 0, r"trials_per_condition=0: must be an integer >= 1"),
    (EXC, ("trials_per_condition",), _DELETE, r"no 'trials_per_condition'"),
    (EXC, ("practice_trials",), -1, r"practice_trials=-1"),
    (EXC, ("colour",), "red", r"colour='red': unknown key"),
    (EXC, ("conditions",), [], r"conditions=\[\]: must be a non-empty list"),
    (EXC, ("conditions", 0, "hints"), "maybe", r"conditions\[0\]\.hints='maybe': choose one of"),
    (EXC, ("conditions", 1, "name"), "guided", r"names must be unique; \['guided'\] repeat"),
    (EXC, ("conditions", 0, "assist"), "confidence", r"conditions\[0\]\.assist='confidence': not a excavator"),
    (EXC, ("conditions",), {"assist": ["none"]}, r"factorial .* is for the indoor env"),
    (EXC, ("tasks",), ["DC"], r"tasks=\['DC'\]: the excavator has one task"),
    (EXC, ("reference",), "oracle", r"reference='oracle': must be one of the condition names"),
    (EXC, ("questionnaire",), "sus", r"questionnaire='sus': use null"),
    (EXC, ("seed",), -3, r"seed=-3"),
    (EXC, ("hints",), {"n_demos": 0}, r"hints.n_demos=0"),
    (EXC, ("hints",), {"mode": "none"}, r"hints.mode='none': the flash card must show the target pose"),
    (EXC, ("hints",), {"demo_variant": "fast"}, r"hints.demo_variant='fast': choose one of"),
    (EXC, ("breaks",), {"between_conditions_s": -1}, r"breaks.between_conditions_s=-1"),
    (EXC, ("name",), "a b", r"name='a b'"),
    (IND, ("tasks",), _DELETE, r"no 'tasks'.*task codes"),
    (IND, ("tasks",), [], r"tasks=\[\]"),
    (IND, ("conditions",), {"assist": ["magic"]}, r"conditions\[0\]\.assist='magic': choose one of"),
    (IND, ("conditions",), {"assist": ["fixed:2"]}, r"'fixed:A' needs a blending weight A in \[0, 1\]"),
    (IND, ("conditions",), {"assist": ["confidence+turbo"]}, r"the only addition is '\+safety'"),
    (IND, ("conditions",), {"latency": [-0.1]}, r"conditions.latency=-0.1"),
    (IND, ("conditions",), {"speed": [1]}, r"conditions.speed=\[1\]: a factorial design has the factors"),
    (IND, ("models",), {"episodes_per_task": 0}, r"models.episodes_per_task=0"),
])
def test_protocol_errors_name_key_value_and_fix(base, path, value, match):
    with pytest.raises(ValueError, match=match):
        parse_protocol(_with(base, path, value))


def test_protocol_type_and_file_errors(tmp_path):
    with pytest.raises(TypeError, match="JSON object"):
        parse_protocol([1, 2])
    with pytest.raises(FileNotFoundError, match="bundled protocols: .*guided_vs_unguided"):
        load_protocol(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json", encoding="utf-8")
    with pytest.raises(ValueError, match="is not valid JSON"):
        load_protocol(bad)
    good = tmp_path / "good.json"
    good.write_text(json.dumps(EXC), encoding="utf-8")
    assert load_protocol(good) == parse_protocol(EXC)


@pytest.mark.parametrize("name", ["guided_vs_unguided", "assistance_latency"])
def test_bundled_protocols_are_valid(name):
    p = load_protocol(name)
    assert p.name == name and p.reference in p.condition_names
