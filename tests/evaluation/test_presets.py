"""One size-preset type for every study: StudyConfig, its sizes and the reproduce stages."""

from __future__ import annotations

import dataclasses

import pytest

from sa_gym import reproduce as rp
from sa_gym.evaluation.assistance import AssistEvalConfig
from sa_gym.evaluation.guidance import GuidanceConfig
from sa_gym.evaluation.paper_tables import EvalConfig
from sa_gym.evaluation.presets import SIZES, StudyConfig, check_size
from sa_gym.evaluation.segmentation import SegmentationConfig

CONFIGS = (EvalConfig, SegmentationConfig, AssistEvalConfig, GuidanceConfig, rp.DemosConfig, rp.RLStageConfig)


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_every_study_config_has_every_size_with_real_fields(cls):
    assert issubclass(cls, StudyConfig) and dataclasses.is_dataclass(cls)
    assert set(cls.PRESETS) == set(SIZES)
    names = set(cls.field_names())
    for size, changes in cls.PRESETS.items():
        assert set(changes) <= names, (size, set(changes) - names)
        cfg = cls.preset(size)
        for k, v in changes.items():
            assert getattr(cfg, k) == v
    assert cls.preset("full") == cls()  # the defaults are the full protocol
    assert set(cls.UNRECORDED) <= names
    d = cls.preset("quick").to_dict()
    assert set(d) == names - set(cls.UNRECORDED)


@pytest.mark.parametrize("cls", CONFIGS, ids=lambda c: c.__name__)
def test_presets_are_fresh_copies(cls):
    a, b = cls.preset("tiny"), cls.preset("tiny")
    for f in cls.field_names():
        va, vb = getattr(a, f), getattr(b, f)
        if isinstance(va, dict):
            assert va is not vb, f  # a caller mutating one preset cannot change the next


def test_coerce_preset_and_replace():
    assert GuidanceConfig.coerce(None) == GuidanceConfig()
    assert GuidanceConfig.coerce("tiny") == GuidanceConfig.preset("tiny")
    c = GuidanceConfig.preset("quick", n_novices=5)
    assert GuidanceConfig.coerce(c) is c and GuidanceConfig.coerce(c, seed=3).seed == 3
    assert c.replace(n_demos=3).n_demos == 3  # a size never silently overrides an explicit setting
    assert GuidanceConfig.preset("quick", n_demos=3).n_demos == 3


def test_bad_sizes_and_settings_are_named():
    with pytest.raises(ValueError, match=r"size='huge' is not a study size; use one of \['full', 'quick', 'tiny'\]"):
        EvalConfig.preset("huge")
    with pytest.raises(ValueError, match="config='huge'"):
        GuidanceConfig.coerce("huge")
    with pytest.raises(ValueError, match="size=True"):
        check_size(True)
    with pytest.raises(TypeError, match=r"GuidanceConfig has no setting\(s\) \['n_novice'\]"):
        GuidanceConfig.preset("full", n_novice=3)
    with pytest.raises(TypeError, match="pass config='quick'"):
        SegmentationConfig.preset("full", quick=True)
    with pytest.raises(TypeError, match="must be a AssistEvalConfig, a size name"):
        AssistEvalConfig.coerce(EvalConfig())
    with pytest.raises(TypeError, match="no setting"):
        EvalConfig().replace(nope=1)


def test_unrecorded_settings_change_no_marker():
    assert EvalConfig.preset("tiny", progress=True).to_dict() == EvalConfig.preset("tiny", progress=False).to_dict()
    assert AssistEvalConfig.preset("quick", n_jobs=1).to_dict() == AssistEvalConfig.preset("quick").to_dict()
    assert AssistEvalConfig.preset("quick", n_seeds=3).to_dict() != AssistEvalConfig.preset("quick").to_dict()


@pytest.mark.parametrize("size", SIZES)
def test_reproduce_stage_settings_derive_the_studies_seeds(size):
    seg = rp.stage_settings("segmentation", size, 7)
    assert (seg.eval_seed, seg.tuning_seed) == (8, 7) and seg == SegmentationConfig.preset(size, eval_seed=8,
                                                                                           tuning_seed=7)
    ae = rp.stage_settings("assistance", size, 7)
    assert (ae.train_seed, ae.test_seed) == (7, 1007)
    assert rp.stage_settings("guidance", size, 7).seed == 7
    for stage in rp.STAGES:
        assert isinstance(rp.stage_settings(stage, size, 0), StudyConfig)
    # JSON lists from a params file become the tuples the settings hold
    assert rp.stage_settings("assistance", size, 0, latencies=[0.0]).latencies == (0.0,)


def test_reproduce_refuses_unknown_stage_settings(tmp_path):
    with pytest.raises(TypeError, match=r"params\['guidance'\]: GuidanceConfig has no setting\(s\) \['novices'\]"):
        rp.reproduce(tmp_path, "tiny", params={"guidance": {"novices": 3}}, progress=False)
    with pytest.raises(ValueError, match=r"guidance.n_novices=\"3\" is not an integer"):
        rp.reproduce(tmp_path, "tiny", params={"guidance": {"n_novices": "3"}}, progress=False)
    assert not any(tmp_path.iterdir())  # refused before anything was written
