"""Learning from demonstrations: plain numpy / scipy / scikit-learn (no gymnasium, no MuJoCo).

Motion clustering (Gao et al. 2016): :class:`MotionClusterer` (DP-GMM, full-ELBO model
selection); autonomous commands by :class:`GaussianMixtureRegressor`.
Online segmentation (excavator paper): :class:`KRLS`, :class:`VectorGP`, :class:`VGPNBC`.
"""

from sa_gym.learning.dpgmm import MotionClusterer, dpgmm_elbo, normal_wishart_log_evidence
from sa_gym.learning.gmr import GaussianMixtureRegressor
from sa_gym.learning.krls import KRLS
from sa_gym.learning.vgp import VectorGP
from sa_gym.learning.vgp_nbc import VGPNBC

__all__ = [
    "KRLS",
    "VGPNBC",
    "GaussianMixtureRegressor",
    "MotionClusterer",
    "VectorGP",
    "dpgmm_elbo",
    "normal_wishart_log_evidence",
]
