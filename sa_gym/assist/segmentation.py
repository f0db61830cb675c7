"""Online segmentation of excavator demonstrations into motion primitives: the segmenter
settings per feature map (:data:`DEFAULT_SEGMENTERS`) and the builders that run them
(:func:`make_segmenter`, :func:`segment_demos`). The excavator paper, Sec. 3.1: VGP-NBC over
KRLS dictionaries (:class:`~sa_gym.learning.VGPNBC`) fed with
:func:`~sa_gym.features.excavator_features` of the recorded demonstrations. The settings are
chosen and the segmentation is evaluated in :mod:`sa_gym.evaluation.segmentation`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from sklearn.gaussian_process.kernels import RBF

from sa_gym.features import excavator_feature_set

__all__ = ["DEFAULT_SEGMENTERS", "make_segmenter", "segment_demos", "stream_demonstrations"]

#: Segmenter settings per feature map: ``features`` go to
#: :func:`~sa_gym.features.excavator_features`, ``vgpnbc`` to :class:`~sa_gym.learning.VGPNBC`
#: (``length_scale`` becomes ``kernel=RBF(length_scale)`` on the scaled inputs). These are
#: the winners of :func:`~sa_gym.evaluation.segmentation.tune_segmenter` over its
#: ``TUNING_GRIDS`` with
#: :func:`tuning_objective` on ``tuning_seed=0`` (6 demonstrations per variant, the size of
#: the evaluation); the evaluation seeds were not used to choose them. The non-grid settings of
#: ``levers`` and ``velocity`` (``lever_floor`` / ``velocity_floor``, ``noise``,
#: ``seed_new_model``, ``on_no_change``) come from a wider coordinate search on the same tuning
#: seed over every documented VGPNBC choice (set size, eta, min_segment, length scale, noise,
#: B prior and weight, ALD threshold, dictionary targets and size, locate_change,
#: threshold_offset, prefer_current, reidentify_by, set_likelihood, seed_new_model,
#: on_no_change, unlikely_quantile, floors); most choices made no difference there. One did
#: for ``velocity``: ``order="test_then_update"`` with ``absorb_unlikely=False`` (a predictive
#: test; outliers stay out of the current model). With the paper's update-then-test order the
#: current model absorbs every sample before it is tested, so within a few samples it bends
#: towards the next phase and the set ``S`` never fills (``lower`` and ``swing_to_truck`` were
#: one model); kept out, the next phase's samples stay unlikely until ``S`` is full.
DEFAULT_SEGMENTERS: dict[str, dict[str, Any]] = {
    "paper": {
        "features": {"feature_map": "paper"},
        "vgpnbc": {"length_scale": 4.0, "noise": 1e-2, "eta": 0.5, "min_segment": 0,
                   "set_size": 10, "max_dictionary": 50},
    },
    "levers": {
        "features": {"feature_map": "levers", "lever_normalize": "direction", "lever_floor": 0.1},
        "vgpnbc": {"length_scale": 8.0, "noise": 0.05, "eta": 1.0, "min_segment": 10,
                   "set_size": 10, "max_dictionary": 50, "seed_new_model": "set", "on_no_change": "slide"},
    },
    "velocity": {
        "features": {"feature_map": "velocity", "velocity_floor": 0.02},
        "vgpnbc": {"length_scale": 16.0, "noise": 0.05, "eta": 1.0, "min_segment": 10,
                   "set_size": 10, "max_dictionary": 50, "seed_new_model": "set",
                   "order": "test_then_update", "absorb_unlikely": False},
    },
}


def make_segmenter(config: Mapping[str, Any]):
    """A fresh :class:`~sa_gym.learning.VGPNBC` from a ``config["vgpnbc"]`` dict."""
    from sa_gym.learning import VGPNBC

    params = dict(config["vgpnbc"])
    ls = params.pop("length_scale", 1.0)
    return VGPNBC(kernel=RBF(float(ls)), **params)


def segment_demos(dataset, config: Mapping[str, Any]):
    """Run one segmenter online over the demonstrations of ``dataset``, one after the other.

    Returns ``(segmenter, feature_set, labels)``: ``labels`` is the segmenter's final
    ``labels_`` over the whole stream (rows as in ``feature_set``).
    """
    fs = excavator_feature_set(dataset, **config["features"])
    seg = stream_demonstrations(make_segmenter(config), fs)
    return seg, fs, seg.labels_


def stream_demonstrations(seg, fs):
    """Feed the feature set's demonstrations to ``seg`` online (``partial_fit`` per
    demonstration, one after the other); returns ``seg``."""
    for e in np.unique(fs.episode):
        rows = fs.episode == e
        seg.partial_fit(fs.X[rows], fs.Y[rows])
    return seg
