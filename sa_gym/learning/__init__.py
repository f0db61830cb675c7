"""Learning from demonstrations: plain numpy / scipy / scikit-learn (no gymnasium, no MuJoCo).

Task learning (Gao et al. 2016): :class:`MotionClusterer` (DP-GMM, full-ELBO model selection),
:class:`SparseOnlineGP` and the one-vs-all :class:`SOGPClassifier`, the LIBSVM baseline
:class:`SVMBaseline`, metrics in :mod:`sa_gym.learning.metrics`; autonomous commands by
:class:`GaussianMixtureRegressor`.
Online segmentation (excavator paper): :class:`KRLS`, :class:`VectorGP`, :class:`VGPNBC`.
"""

from sa_gym.learning.dpgmm import MotionClusterer, dpgmm_elbo, normal_wishart_log_evidence
from sa_gym.learning.gmr import GaussianMixtureRegressor
from sa_gym.learning.krls import KRLS
from sa_gym.learning.sogp import SOGPClassifier, SparseOnlineGP
from sa_gym.learning.svm import SVMBaseline
from sa_gym.learning.vgp import VectorGP
from sa_gym.learning.vgp_nbc import VGPNBC

__all__ = [
    "KRLS",
    "VGPNBC",
    "GaussianMixtureRegressor",
    "MotionClusterer",
    "SOGPClassifier",
    "SVMBaseline",
    "SparseOnlineGP",
    "VectorGP",
    "dpgmm_elbo",
    "normal_wishart_log_evidence",
]
