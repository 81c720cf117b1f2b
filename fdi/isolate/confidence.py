"""How sure an isolation is: the margin of the best class over its nearest rival.

The isolator's class scores (:class:`fdi.isolate.Isolator`) sum to 1; the class
named is the best one. Its score alone says little: four classes sharing the mass
evenly give each 0.25, and a score of 0.5 is a clear decision against three rivals
at 0.17 but a coin toss against one at 0.45. The decision rests on the **margin**::

    margin = s_best - max_{c rival of best} s_c

where the rivals of a class are the classes the residuals can tell from it. An
actuator fault and an external torque on one joint are the same torque at the
plant (:mod:`fdi.isolate.signatures`): the isolator splits a constant one-joint
torque's score equally between them, so neither is the other's rival, and the
margin of either is taken over sensor and model change. Every other pair is
separable and rivals.

An isolation whose margin is below :data:`MIN_MARGIN` (the level
:attr:`fdi.isolate.IsolatorConfig.min_margin` defaults to) is reported as **low
confidence**: its best class is kept, flagged, and counted as such by the scoring
(``low_confidence`` in ``run.metrics["diagnosis"]``), never passed off as sure.

Worked example: scores sensor 0.10, actuator 0.40, external 0.40, model change 0.10
give actuator (the configured class of the tie) with confidence 0.40 and margin
0.40 - 0.10 = 0.30; sensor 0.45, actuator 0.30, external 0.15, model change 0.10
give sensor with margin 0.45 - 0.30 = 0.15, below 0.2: low confidence.
"""

from __future__ import annotations

from collections.abc import Mapping

from fdi.faults.spec import FaultClass

__all__ = ["MIN_MARGIN", "TIED", "margin", "rivals"]

#: Margin below which an isolation is low confidence (default of
#: :attr:`fdi.isolate.IsolatorConfig.min_margin`): below every sensor, one-joint torque
#: and payload decision ``benchmarks/isolation.py`` measures on arm2dof's unseen motions
#: at twice the MDF (0.28 and up), above the median of the small tool collisions whose
#: rival is model change (0.21); docs/isolation.md.
MIN_MARGIN = 0.2

#: Classes the residuals cannot tell apart, which are not each other's rivals.
TIED: tuple[frozenset[FaultClass], ...] = (frozenset({FaultClass.ACTUATOR, FaultClass.EXTERNAL}),)


def rivals(cls: FaultClass) -> tuple[FaultClass, ...]:
    """The classes a decision for ``cls`` is measured against (all but its tied partners)."""
    tied = {c for pair in TIED if cls in pair for c in pair}
    return tuple(c for c in FaultClass if c is not cls and c not in tied)


def margin(scores: Mapping[FaultClass, float], cls: FaultClass) -> float:
    """``s_cls - max`` over the rivals of ``cls`` (1 when it has none), in [-1, 1].

    Args:
        scores: Score per class.
        cls: The class named.
    """
    # margin = s_best - max_{c rival of best} s_c
    others = [float(scores.get(c, 0.0)) for c in rivals(cls)]
    return float(scores.get(cls, 0.0)) - (max(others) if others else 0.0)
