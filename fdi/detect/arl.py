"""Average run length (ARL) of the CUSUM on Gaussian observations.

One-sided upper CUSUM ``S_k = max(0, S_{k-1} + x_k - k)``, alarm when ``S_k > h``,
started at ``S_0 = 0``, on i.i.d. ``x ~ N(μ, 1)``. The ARL is the expected
number of observations up to and including the alarm. Three ways to compute it:

* **Siegmund (1985)** corrected diffusion approximation, with ``Δ = μ - k`` and
  ``b = h + 1.166`` (``1.166 ≈ 2 · 0.583``, the overshoot correction
  ``-ζ(1/2)/√(2π)`` on each side):

      ARL ≈ (exp(-2Δb) + 2Δb - 1) / (2Δ²),   ARL ≈ b² when Δ = 0.

* **Integral equation** (Page 1954; Goel & Wu 1971): ``L(u)``, the ARL from
  ``S_0 = u``, solves

      L(u) = 1 + L(0) Φ(k - μ - u) + ∫₀ʰ L(y) φ(y - u + k - μ) dy,

  solved by the Nyström method with Gauss–Legendre nodes on ``[0, h]``.
* **Markov chain** (Brook & Evans 1972): ``[0, h]`` cut into ``m`` states of
  width ``w = 2h / (2m - 1)`` (state 0 holds ``S = 0``), ``ARL = [(I - R)⁻¹ 1]₀``
  with ``R`` the transition probabilities among the non-absorbing states.

The two-sided CUSUM (both sums restarted after an alarm) has, to a very good
approximation (Lucas & Crosier 1982),

    1 / ARL = 1 / ARL⁺(μ) + 1 / ARL⁺(-μ).
"""

from __future__ import annotations

import enum
import functools
import math

import numpy as np

__all__ = [
    "ArlMethod",
    "SIEGMUND_CORRECTION",
    "cusum_arl",
    "cusum_arl_one_sided",
    "cusum_threshold_for_arl",
]

#: Siegmund's overshoot correction added to ``h``: ``b = h + 1.166``.
SIEGMUND_CORRECTION = 1.166


class ArlMethod(enum.Enum):
    """How :func:`cusum_arl` computes the average run length."""

    SIEGMUND = "siegmund"
    INTEGRAL = "integral"
    MARKOV = "markov"


def _check(drift: float, threshold: float) -> None:
    if not drift >= 0:
        raise ValueError(f"drift must be >= 0, got {drift}")
    if not threshold > 0:
        raise ValueError(f"threshold must be > 0, got {threshold}")


def _siegmund(drift: float, threshold: float, mean: float) -> float:
    delta = mean - drift
    b = threshold + SIEGMUND_CORRECTION
    if abs(delta) < 1e-9:
        return b * b
    x = 2.0 * delta * b
    # (exp(-2Δb) + 2Δb - 1) / (2Δ²), with expm1 for accuracy near Δ = 0
    return (math.expm1(-x) + x) / (2.0 * delta * delta)


@functools.lru_cache(maxsize=64)
def _legendre(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    from scipy import special

    y, w = special.roots_legendre(nodes)
    return y, w


def _integral(drift: float, threshold: float, mean: float, nodes: int) -> float:
    from scipy import stats

    y, w = _legendre(nodes)
    y = 0.5 * threshold * (y + 1.0)
    w = 0.5 * threshold * w
    c = drift - mean
    u = np.concatenate([[0.0], y])  # L(0) first, then L(y_i)
    # L(u) = 1 + L(0) Φ(c - u) + Σ_j w_j φ(y_j - u + c) L(y_j)
    a = np.zeros((nodes + 1, nodes + 1))
    a[:, 0] = stats.norm.cdf(c - u)
    a[:, 1:] = w * stats.norm.pdf(y[None, :] - u[:, None] + c)
    sol = np.linalg.solve(np.eye(nodes + 1) - a, np.ones(nodes + 1))
    return float(sol[0])


def _markov(drift: float, threshold: float, mean: float, states: int) -> float:
    from scipy import stats

    m = states
    width = 2.0 * threshold / (2 * m - 1)
    c = drift - mean
    centre = np.arange(m) * width
    upper = (np.arange(m) + 0.5) * width  # upper edge of each state
    # P(state i -> state j) = Φ(edge_j - iw + c) - Φ(edge_{j-1} - iw + c)
    cdf = stats.norm.cdf(upper[None, :] - centre[:, None] + c)
    r = np.diff(np.concatenate([np.zeros((m, 1)), cdf], axis=1), axis=1)
    sol = np.linalg.solve(np.eye(m) - r, np.ones(m))
    return float(sol[0])


def _nodes(threshold: float) -> int:
    # About 6 nodes per unit of h (the kernel's width is one standard deviation).
    return int(min(400, max(48, math.ceil(6.0 * threshold))))


def cusum_arl_one_sided(
    drift: float,
    threshold: float,
    mean: float = 0.0,
    *,
    method: ArlMethod = ArlMethod.INTEGRAL,
    nodes: int | None = None,
) -> float:
    """ARL of the upper one-sided CUSUM on ``N(mean, 1)`` observations.

    Args:
        drift: Reference value ``k``, >= 0.
        threshold: Decision threshold ``h``, > 0.
        mean: Mean ``μ`` of the observations (0 for ARL₀, the shift for ARL₁).
        method: Approximation or numerical solution (see the module docstring).
        nodes: Quadrature nodes (integral) or states (Markov chain); default
            ``max(48, 6 h)`` nodes (converged to ~1e-9) or ``max(200, 40 h)``
            states (error ~1e-3, falling as ``1 / m²``).

    Returns:
        Expected number of observations to the first alarm, starting from ``S = 0``.
    """
    _check(drift, threshold)
    if method is ArlMethod.SIEGMUND:
        return _siegmund(drift, threshold, mean)
    if method is ArlMethod.INTEGRAL:
        return _integral(drift, threshold, mean, nodes or _nodes(threshold))
    return _markov(drift, threshold, mean, nodes or max(200, math.ceil(40.0 * threshold)))


def cusum_arl(
    drift: float,
    threshold: float,
    mean: float = 0.0,
    *,
    method: ArlMethod = ArlMethod.INTEGRAL,
    nodes: int | None = None,
) -> float:
    """ARL of the two-sided CUSUM: ``1 / ARL = 1 / ARL⁺(μ) + 1 / ARL⁺(-μ)``.

    Args and returns as :func:`cusum_arl_one_sided`.
    """
    up = cusum_arl_one_sided(drift, threshold, mean, method=method, nodes=nodes)
    down = cusum_arl_one_sided(drift, threshold, -mean, method=method, nodes=nodes)
    return 1.0 / (1.0 / up + 1.0 / down)


def cusum_threshold_for_arl(
    arl0: float, drift: float, *, method: ArlMethod = ArlMethod.INTEGRAL, two_sided: bool = True
) -> float:
    """Threshold ``h`` whose in-control ARL (``μ = 0``) equals ``arl0`` observations.

    Siegmund's closed form gives the starting bracket; the chosen method refines it.

    Raises:
        ValueError: If ``arl0 <= 1`` or no ``h`` in (0, 200] reaches it.
    """
    if not arl0 > 1:
        raise ValueError(f"arl0 must be > 1 observation, got {arl0}")
    arl = cusum_arl if two_sided else cusum_arl_one_sided

    def gap(h: float, m: ArlMethod) -> float:
        return math.log(arl(drift, h, 0.0, method=m)) - math.log(arl0)

    def solve(m: ArlMethod, lo: float, hi: float) -> float:
        from scipy import optimize

        while gap(hi, m) < 0:
            lo, hi = hi, hi + 2.0 * (hi - lo) + 1.0
            if hi > 200:
                raise ValueError(f"no threshold up to 200 gives ARL0 = {arl0} with drift {drift}")
        while lo > 1e-6 and gap(lo, m) > 0:
            lo, hi = max(1e-6, lo - 2.0 * (hi - lo)), lo
        if gap(lo, m) > 0:
            return lo
        return float(optimize.brentq(gap, lo, hi, args=(m,), xtol=1e-10, rtol=1e-12))

    guess = solve(ArlMethod.SIEGMUND, 1e-6, 1.0)
    if method is ArlMethod.SIEGMUND:
        return guess
    return solve(method, max(1e-6, guess - 0.25), guess + 0.25)
