"""The contact action leaves, re-exported from the modules that define them (this name stays
importable):

* :mod:`bt_assembly.skills.touch`: ``MakeContact`` and :func:`with_f_des`;
* :mod:`bt_assembly.skills.tilt_probe`: ``ProbeTilt`` and :data:`KICK_SETTLE_FRAC`;
* :mod:`bt_assembly.skills.entrance`: ``Engage`` and ``SpiralSearch``;
* :mod:`bt_assembly.skills.push`: ``Push``.
"""

from bt_assembly.skills.entrance import Engage, SpiralSearch
from bt_assembly.skills.push import Push
from bt_assembly.skills.tilt_probe import KICK_SETTLE_FRAC, ProbeTilt
from bt_assembly.skills.touch import MakeContact, with_f_des

__all__ = ["KICK_SETTLE_FRAC", "Engage", "MakeContact", "ProbeTilt", "Push", "SpiralSearch",
           "with_f_des"]
