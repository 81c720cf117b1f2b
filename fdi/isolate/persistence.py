"""Whether a fault still acts later: a payload persists, a tool collision ends.

A point mass ``dm`` picked up at the tool and a force ``F = dm g0`` pushing down on
it give the same residual, ``dm J_p(q)^T g0`` (the tool's inertia term apart), so a
window of ``isolation_delay`` after the detection cannot tell them apart. Their time
profiles differ: a payload stays, a collision ends. Given a fault's expected torque
``c_k`` over the last part of a longer window and the residual there (less the
healthy reference before the detection), the fault still acts while the residual's
projection on it is at least :data:`PERSISTENCE` of it::

    share = sum_k r_k . c_k / sum_k |c_k|²  >=  PERSISTENCE

``share`` is 1 for a fault that stays as estimated and 0 for one that has ended.

:func:`ended_collision` turns a payload isolation whose tool force has ended into
the collision it was: class ``external`` on the outermost joint the force loaded
(the isolator's ``collision_joint`` feature), with the pair's two scores;
:func:`confirmed_payload` gives a payload whose torque stayed the pair's two scores
(the doubt between the two, which the margin measured, is resolved).
"""

from __future__ import annotations

import numpy as np

from fdi.faults.spec import FaultClass
from fdi.isolate.confidence import margin
from fdi.isolate.isolator import Isolation, IsolatorConfig

__all__ = ["PERSISTENCE", "confirmed_payload", "ended_collision", "persists", "tail_length"]

#: Share of the estimated fault's torque the residual keeps over the tail of the window
#: for the fault to count as still acting (halfway between gone, 0, and there, 1).
PERSISTENCE = 0.5


def tail_length(n: int) -> int:
    """Samples of the window's tail the test reads: its last quarter, at least 2."""
    return max(2, n // 4)


def persists(torque: np.ndarray, residual: np.ndarray, share: float = PERSISTENCE) -> bool:
    """Whether ``residual`` ``(n, nv)`` still holds ``share`` of ``torque`` ``(n, nv)``, N·m.

    ``sum_k r_k . c_k / sum_k |c_k|² >= share``; ``False`` for a zero or non-finite
    ``torque`` (nothing to confirm).

    Raises:
        ValueError: The two series differ in shape.
    """
    c = np.asarray(torque, dtype=np.float64)
    r = np.asarray(residual, dtype=np.float64)
    if c.shape != r.shape:
        raise ValueError(f"torque {c.shape} and residual {r.shape} must have one shape")
    norm = float(np.sum(c * c))
    if not (norm > 0.0 and np.isfinite(norm)):
        return False
    kept = float(np.sum(r * c)) / norm
    return bool(np.isfinite(kept) and kept >= share)


def ended_collision(iso: Isolation, after: float, config: IsolatorConfig) -> Isolation:
    """The collision a payload isolation ``iso`` was, its tool force gone ``after`` s on.

    Class ``external`` on ``iso.features["collision_joint"]`` (the outermost joint with
    a significant residual), confidence the payload's and the external score summed
    (the force's end tells the pair apart), model change 0.
    """
    why = (
        f"a tool force along gravity (as a payload of {iso.features.get('payload_kg', 0.0):.2f} "
        f"kg) that ended within {after:.3g} s of its detection: a collision"
    )
    joint = int(iso.features.get("collision_joint", 0))
    return _decided(iso, FaultClass.EXTERNAL, FaultClass.MODEL_CHANGE, joint, why, config)


def confirmed_payload(iso: Isolation, after: float, config: IsolatorConfig) -> Isolation:
    """The payload isolation ``iso``, its torque still there ``after`` s on: not a collision.

    Class ``model_change`` at the tool (joint 0), confidence the payload's and the
    external score summed (a collision pushing down would have ended), external 0.
    """
    why = (
        f"{iso.explanation.split(': ', 1)[-1] if iso.low_confidence else iso.explanation}; "
        f"still there {after:.3g} s after its detection: a payload, not a collision"
    )
    return _decided(iso, FaultClass.MODEL_CHANGE, FaultClass.EXTERNAL, 0, why, config)


def _decided(
    iso: Isolation,
    cls: FaultClass,
    other: FaultClass,
    joint: int,
    why: str,
    config: IsolatorConfig,
) -> Isolation:
    """``iso`` decided for ``cls`` over ``other``, the pair's two scores on ``cls``."""
    scores = dict(iso.scores)
    scores[cls] += scores[other]
    scores[other] = 0.0
    best = scores[cls]
    gap = margin(scores, cls)
    low = gap < config.min_margin
    if low:
        why = f"low confidence (margin {gap:.2f} < {config.min_margin:g}): {why}"
    feats = {**iso.features, "margin": gap}
    return Isolation(joint, cls, best, scores, why, feats, margin=gap, low_confidence=low)
