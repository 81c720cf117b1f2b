"""The shipped detectors, registered by their classes (see :mod:`fdi.detect.registry`).

In a diagnosis the residual detectors watch the momentum residual (N·m) and the
kinematic consistency residual (rad/s) of each joint, normalised to their
fault-free spread; the χ² test watches the Kalman NIS. Their defaults
(:meth:`~fdi.Detector.defaults`): the threshold test on ``|z|`` with a debounce
of 3 samples, CUSUM tuned for a shift of 4 standard deviations, GLR over 30
samples, and the χ² test summing the diagnosis's ``chi2_window`` NIS samples of
``nv`` degrees of freedom each.
"""

from __future__ import annotations

from fdi.detect.chi2 import Chi2
from fdi.detect.cusum import Cusum
from fdi.detect.glr import Glr
from fdi.detect.registry import DETECTORS
from fdi.detect.threshold import Threshold

__all__ = ["DETECTORS", "SHIPPED"]

#: The detectors of the toolkit, in the order a diagnosis runs them by default.
SHIPPED = DETECTORS.ship((Threshold, Cusum, Glr, Chi2))
