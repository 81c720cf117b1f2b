"""Mamdani inference of a fuzzy rule base, vectorised over a batch of inputs.

For scaled inputs ``(E, EC)`` clipped to their universes, rule ``(i, j)`` of a
table fires with strength ``w_ij = min(mu_i(E), nu_j(EC))`` (min for AND); the
clipping level of output set ``k`` is ``alpha_k = max_{(i,j) -> k} w_ij`` (min
implication, max aggregation), and the output is the centroid

    y* = ∫ y mu(y) dy / ∫ mu(y) dy,   mu(y) = max_k min(alpha_k, o_k(y)),

over the output universe (0 where no rule fires). The three tables
(``Kp, Ki, Kd``) share the inputs and the output sets. Two methods:

- ``exact``: the centroid integrated analytically over the piecewise-linear
  aggregate (:mod:`fdi.control._centroid`), exact up to rounding; about 5 µs
  per input pair for the three outputs. For analysis and as the reference.
- ``surface``: the exact method evaluated once on a grid, interpolated in the
  loop (:mod:`fdi.control.surface`); about 0.1 µs per input pair in a batch,
  within 1.5e-4 (``liu7x7``) and 2.3e-4 (``seed7x9``) of the output range of
  the exact method.
"""

from __future__ import annotations

import enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.control._compiled import compile_rules
from fdi.control.rulebase import RuleBase
from fdi.control.surface import DEFAULT_CELLS_PER_SPACING, control_surface

__all__ = ["InferenceMethod", "MamdaniInference"]


class InferenceMethod(enum.Enum):
    """How a rule base is evaluated."""

    EXACT = "exact"
    SURFACE = "surface"


class MamdaniInference:
    """Evaluate a rule base on batches of scaled inputs ``(E, EC)``.

    Args:
        rule_base: The rule base.
        method: ``exact`` or ``surface``.
        cells_per_spacing: Surface grid resolution (``surface`` only), grid
            cells per set spacing along each axis.

    Calling the object with ``E`` and ``EC`` of a common shape returns the
    normalised increments ``(dKp, dKi, dKd)`` in output-universe units, shape
    ``E.shape + (3,)``. Inputs are clipped to their universes first.
    """

    def __init__(
        self,
        rule_base: RuleBase,
        *,
        method: InferenceMethod = InferenceMethod.SURFACE,
        cells_per_spacing: int = DEFAULT_CELLS_PER_SPACING,
    ) -> None:
        self.rule_base = rule_base
        self.method = InferenceMethod(method)
        self._rules = compile_rules(rule_base)
        self._surface = (
            control_surface(rule_base, int(cells_per_spacing))
            if self.method is InferenceMethod.SURFACE
            else None
        )

    def __call__(self, e: ArrayLike, ec: ArrayLike) -> NDArray[np.float64]:
        """Normalised gain increments ``(..., 3)`` for scaled inputs."""
        if self._surface is not None:
            return self._surface(np.asarray(e, dtype=float), np.asarray(ec, dtype=float))
        return self.exact(e, ec)

    def exact(self, e: ArrayLike, ec: ArrayLike) -> NDArray[np.float64]:
        """Exact inference, shape ``broadcast(e, ec).shape + (3,)``."""
        ea, eca = np.broadcast_arrays(np.asarray(e, dtype=float), np.asarray(ec, dtype=float))
        shape = ea.shape
        ea = np.clip(ea.reshape(-1), *self.rule_base.e.universe)
        eca = np.clip(eca.reshape(-1), *self.rule_base.ec.universe)
        return self._rules.exact(ea, eca).reshape(shape + (3,))

    def strengths(self, e: ArrayLike, ec: ArrayLike) -> NDArray[np.float64]:
        """Clipping levels of the output sets, shape ``broadcast(e, ec).shape + (3, K)``."""
        ea, eca = np.broadcast_arrays(np.asarray(e, dtype=float), np.asarray(ec, dtype=float))
        shape = ea.shape
        ea = np.clip(ea.reshape(-1), *self.rule_base.e.universe)
        eca = np.clip(eca.reshape(-1), *self.rule_base.ec.universe)
        return self._rules.alpha(ea, eca).reshape(shape + (3, self._rules.n_labels))
