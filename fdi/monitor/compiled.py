"""The compiled diagnosis step: numba kernels for the observers, adaptation and detectors.

With ``[diagnosis] compiled = true`` (the default) a :class:`~fdi.monitor.pipeline.BatchDiagnosis`
steps with compiled per-row loops instead of numpy calls on small arrays: the
observers' intake of a sample (:mod:`fdi.observers._terms_kernel`), the momentum
observer (:mod:`fdi.observers._momentum_kernel`), the Kalman observer
(:mod:`fdi.observers._kalman_kernel`), the model adaptation and its hold
(:mod:`fdi.monitor._adaptation_kernel`), the consistency residual
(:mod:`fdi.monitor._step_kernel`) and the CUSUM, GLR, χ² and threshold detectors
(:mod:`fdi.detect._kernels`); the dynamics (Pinocchio), the onsets, the isolation,
the re-basing and any detector without a kernel stay in Python. The regular step
calls them as three fused kernel calls (:mod:`fdi.monitor.fused`: the observers,
the command, the detectors), bit for bit the per-part calls. The numpy path is
the reference: the kernels perform its floating-point operations in its order (bit
for bit), the Kalman kernel too on arms of up to two joints and up to rounding in
``S^-1`` above (an LU factorisation where numpy calls LAPACK).

numba is imported with the kernel modules when the first compiled diagnosis is
built, not by ``import fdi``. The kernels carry their signatures, so importing a
kernel module compiles them, or loads them from numba's on-disk cache: in the
package's ``__pycache__`` folders, or, when those are not writable, in the user's
cache directory (``~/.cache/numba``), or wherever ``NUMBA_CACHE_DIR`` points; each
module then calls its kernels once on one sample (numba sets up a kernel's dispatch
on its first call). The first step of a diagnosis pays neither.
"""

from __future__ import annotations

from collections.abc import Iterable

from fdi.detect.base import BatchDetector
from fdi.monitor.adaptation import ExcursionHold, ModelAdaptation
from fdi.observers.base import Observer
from fdi.observers.kalman import KalmanObserver
from fdi.observers.momentum import MomentumObserver
from fdi.observers.terms import DynamicsTerms

__all__ = ["use_compiled"]


def use_compiled(
    observers: Iterable[Observer],
    detectors: Iterable[BatchDetector],
    on: bool = True,
    parts: Iterable[ModelAdaptation | ExcursionHold | DynamicsTerms | None] = (),
) -> list[str]:
    """Switch the parts that have a kernel to it (``on``) or to numpy.

    Args:
        observers: The diagnosis's observers.
        detectors: Its detectors.
        on: Compiled (``True``) or the numpy reference.
        parts: Its model adaptation, excursion hold and the observers' shared terms
            (``None``: not in the diagnosis).

    Returns:
        The names of the detectors and of the observer and part classes now running
        compiled.
    """
    done = []
    for obs in observers:
        if isinstance(obs, KalmanObserver | MomentumObserver):
            obs.use_compiled(on)
            if obs.compiled:
                done.append(type(obs).__name__)
    for part in parts:
        if part is not None:
            part.use_compiled(on)
            if part.compiled:
                done.append(type(part).__name__)
    for det in detectors:
        if det.use_compiled(on):
            done.append(det.name)
    return done
