"""A rule base compiled to arrays: membership banks, rule-to-label maps, exact centroids."""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

from fdi.control._centroid import CentroidKernel
from fdi.control.membership import MembershipBank
from fdi.control.rulebase import RuleBase

__all__ = ["CompiledRules", "compile_rules"]

_CHUNK = 4096


class CompiledRules:
    """Mamdani inference of one rule base, vectorised over a batch of input pairs.

    Rule ``(i, j)`` of a table fires with ``w_ij = min(mu_i(E), nu_j(EC))``; the
    clipping level of output set ``k`` is ``alpha_k = max_{(i,j) -> k} w_ij``.
    """

    def __init__(self, rb: RuleBase) -> None:
        self.rule_base = rb
        self.e_bank = MembershipBank(rb.e.functions)
        self.ec_bank = MembershipBank(rb.ec.functions)
        self.e_universe = rb.e.universe
        self.ec_universe = rb.ec.universe
        self.kernel = CentroidKernel(rb.output.functions, rb.output.universe)
        k = self.kernel.n_sets
        labels = rb.table_indices().reshape(3, -1)  # (3, R): output set of rule r per gain
        n_rules = labels.shape[1]
        # Rules sorted by (gain, label): maximum.reduceat over the runs gives alpha.
        key = (np.arange(3)[:, None] * k + labels).reshape(-1)
        order = np.argsort(key, kind="stable")
        self._rule_order = order % n_rules
        sorted_key = key[order]
        self._starts = np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]])
        self._dest = sorted_key[self._starts]  # flat (gain * k + label) of each run
        self.n_labels = k

    def alpha(self, e: NDArray[np.float64], ec: NDArray[np.float64]) -> NDArray[np.float64]:
        """Clipping levels ``(M, 3, K)`` for inputs ``(M,)`` already clipped to the universes."""
        mu = self.e_bank(e)  # (M, n_e)
        nu = self.ec_bank(ec)  # (M, n_ec)
        # w_ij = min(mu_i(E), nu_j(EC))
        w = np.minimum(mu[:, :, None], nu[:, None, :]).reshape(e.shape[0], -1)
        runs = np.maximum.reduceat(w[:, self._rule_order], self._starts, axis=1)
        out = np.zeros((e.shape[0], 3 * self.n_labels))
        out[:, self._dest] = runs
        return out.reshape(-1, 3, self.n_labels)

    def moments(self, e: NDArray[np.float64], ec: NDArray[np.float64]) -> NDArray[np.float64]:
        """Areas and moments ``(M, 6)``: ``A_kp, A_ki, A_kd, M_kp, M_ki, M_kd``."""
        out = np.empty((e.shape[0], 6))
        for s in range(0, e.shape[0], _CHUNK):
            sl = slice(s, s + _CHUNK)
            area, moment = self.kernel.moments(self.alpha(e[sl], ec[sl]))
            out[sl, :3] = area
            out[sl, 3:] = moment
        return out

    def exact(self, e: NDArray[np.float64], ec: NDArray[np.float64]) -> NDArray[np.float64]:
        """Centroids ``(M, 3)`` (0 where no rule fires) for clipped inputs ``(M,)``."""
        am = self.moments(e, ec)
        return np.divide(am[:, 3:], am[:, :3], out=np.zeros((e.shape[0], 3)), where=am[:, :3] > 0)


@functools.lru_cache(maxsize=16)
def compile_rules(rb: RuleBase) -> CompiledRules:
    """Compile a rule base (cached per rule base)."""
    return CompiledRules(rb)
