"""Learning from demonstrations: plain numpy / scipy / scikit-learn (no gymnasium, no MuJoCo).

Online segmentation (excavator paper): :class:`KRLS`, :class:`VectorGP`, :class:`VGPNBC`.
"""

from sa_gym.learning.krls import KRLS
from sa_gym.learning.vgp import VectorGP
from sa_gym.learning.vgp_nbc import VGPNBC

__all__ = ["KRLS", "VGPNBC", "VectorGP"]
