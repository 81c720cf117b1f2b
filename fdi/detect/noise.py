"""Per-channel normalisation of a detector's input: offset and scale fitted on fault-free data.

Every detector works on the normalised statistic

    z = (r - offset) / scale

per channel (joint). For a residual, ``offset`` is its fault-free mean and ``scale``
its standard deviation, so ``z ~ N(0, 1)`` when the residual is Gaussian and
healthy; for a normalised innovation squared (NIS) ``offset`` is 0 and ``scale``
its inflation over the χ² distribution it should follow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from fdi.errors import ConfigError

__all__ = ["MAD_TO_STD", "NoiseModel", "as_series"]

#: ``1 / Φ⁻¹(3/4)``: the median absolute deviation times this is a consistent
#: estimate of a Gaussian standard deviation.
MAD_TO_STD = 1.482602218505602


def as_series(series: ArrayLike, *, name: str = "series") -> NDArray[np.float64]:
    """A float copy of a series shaped ``(n, nv)`` or ``(n, B, nv)``, as ``(n, B, nv)``.

    Raises:
        ValueError: If the array has another number of dimensions or no samples.
    """
    x = np.array(series, dtype=np.float64)
    if x.ndim == 2:
        x = x[:, None, :]
    if x.ndim != 3 or x.shape[0] == 0 or x.shape[1] == 0 or x.shape[2] == 0:
        raise ValueError(
            f"{name} must be shaped (n, nv) or (n, B, nv) with n, B, nv >= 1, got {x.shape}"
        )
    return x


@dataclass(frozen=True)
class NoiseModel:
    """Offset and scale of each channel of a detector's input.

    Attributes:
        offset: Fault-free mean per channel, in the input's unit (N·m for a torque residual).
        scale: Fault-free spread per channel (standard deviation of a residual,
            inflation factor of a NIS), in the input's unit, > 0.
        quantum: Quantisation step per channel the scale was floored with, in the
            input's unit (0: none; empty: not recorded).
    """

    offset: tuple[float, ...]
    scale: tuple[float, ...]
    quantum: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if len(self.scale) == 0:
            raise ConfigError("needs at least one channel", key="scale")
        if len(self.offset) != len(self.scale):
            raise ConfigError(
                f"has {len(self.offset)} values but scale has {len(self.scale)}", key="offset"
            )
        for i, s in enumerate(self.scale):
            if not (math.isfinite(s) and s > 0):
                raise ConfigError(f"must be finite and > 0, got {s}", key=f"scale[{i}]")
        for i, o in enumerate(self.offset):
            if not math.isfinite(o):
                raise ConfigError(f"must be finite, got {o}", key=f"offset[{i}]")
        if self.quantum and len(self.quantum) != len(self.scale):
            raise ConfigError(
                f"has {len(self.quantum)} values but scale has {len(self.scale)}", key="quantum"
            )

    @property
    def nv(self) -> int:
        """Number of channels."""
        return len(self.scale)

    @classmethod
    def identity(cls, nv: int) -> NoiseModel:
        """No normalisation: offset 0 and scale 1 on ``nv`` channels."""
        return cls(offset=(0.0,) * nv, scale=(1.0,) * nv)

    @classmethod
    def fit(
        cls, series: ArrayLike, *, robust: bool = True, quantum: ArrayLike | None = None
    ) -> NoiseModel:
        """Fit a residual's mean and standard deviation per channel.

        NaN samples (sensor dropouts) are ignored. A channel with a quantisation
        step ``Δ`` (a residual computed from encoder counts) gets the scale
        ``sqrt(σ̂² + Δ² / 12)``, the spread of its samples plus the variance of a
        uniform rounding error: a residual that takes only a few levels (a nearly
        still joint) has a median-based spread far below one step, which would put
        every step many standard deviations out. Where the median-based spread is
        below half a step, ``σ̂`` is the samples' standard deviation instead: on such
        a lattice the median absolute deviation measures the noise between the
        levels, not the steps (a still joint on an encoder edge whose consistency
        residual sits at 0 in over half its samples and flickers by 1-3 counts in
        the rest).

        Args:
            series: Fault-free residuals ``(n, nv)`` or ``(n, B, nv)``.
            robust: Use the median and ``1.4826 · median |r - median|`` (a few
                outliers or a short transient do not inflate them); otherwise the
                mean and the sample standard deviation.
            quantum: Quantisation step ``Δ`` of each channel ``(nv,)`` or one for all,
                in the residual's unit; 0 or ``None``: not quantised.

        Raises:
            ValueError: If a channel has fewer than two valid samples or no spread,
                or ``quantum`` has another number of channels or a negative value.
        """
        xs = as_series(series)
        x = xs.reshape(-1, xs.shape[2])
        _check_valid(x)
        if robust:
            offset = np.nanmedian(x, axis=0)
            scale = MAD_TO_STD * np.nanmedian(np.abs(x - offset), axis=0)
        else:
            offset = np.nanmean(x, axis=0)
            scale = np.nanstd(x, axis=0, ddof=1)
        if quantum is None:
            _check_spread(scale)
            return cls(offset=tuple(offset.tolist()), scale=tuple(scale.tolist()))
        step = np.broadcast_to(np.asarray(quantum, dtype=np.float64), scale.shape)
        if not np.all(np.isfinite(step) & (step >= 0)):
            raise ValueError(f"quantum must be finite and >= 0 per channel, got {quantum}")
        if robust:  # σ̂ = std where the median spread resolves less than Δ / 2
            lattice = scale < 0.5 * step
            if lattice.any():
                scale = np.where(lattice, np.nanstd(x, axis=0, ddof=1), scale)
        # scale² = σ̂² + Δ²/12
        scale = np.sqrt(scale * scale + step * step / 12.0)
        _check_spread(scale)
        return cls(
            offset=tuple(offset.tolist()),
            scale=tuple(scale.tolist()),
            quantum=tuple(step.tolist()),
        )

    @classmethod
    def fit_nis(cls, series: ArrayLike, dof: int, *, robust: bool = True) -> NoiseModel:
        """Fit the inflation of a NIS series over its χ²(dof) distribution, per channel.

        ``scale = median(NIS) / median(χ²_dof)`` (robust) or ``mean(NIS) / dof``,
        and ``offset = 0``: a consistent filter gives ``scale ≈ 1``.

        Raises:
            ValueError: If a channel has fewer than two valid samples or is all zero.
        """
        from scipy import stats

        xs = as_series(series)
        x = xs.reshape(-1, xs.shape[2])
        _check_valid(x)
        if robust:
            scale = np.nanmedian(x, axis=0) / stats.chi2.median(dof)
        else:
            scale = np.nanmean(x, axis=0) / dof
        _check_spread(scale)
        return cls(offset=(0.0,) * x.shape[1], scale=tuple(scale.tolist()))

    def arrays(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``offset`` and ``scale`` as float arrays ``(nv,)``."""
        return np.array(self.offset, dtype=np.float64), np.array(self.scale, dtype=np.float64)

    def normalise(self, series: ArrayLike) -> NDArray[np.float64]:
        """``z = (r - offset) / scale`` over any array whose last axis is the channel."""
        offset, scale = self.arrays()
        return (np.asarray(series, dtype=np.float64) - offset) / scale


def _check_valid(x: NDArray[np.float64]) -> None:
    counts = np.count_nonzero(~np.isnan(x), axis=0)
    bad = np.flatnonzero(counts < 2)
    if bad.size:
        raise ValueError(
            f"channel {int(bad[0]) + 1} has {int(counts[bad[0]])} valid samples; "
            "fitting the noise needs at least 2"
        )


def _check_spread(scale: NDArray[np.float64]) -> None:
    bad = np.flatnonzero(~(scale > 0))
    if bad.size:
        raise ValueError(
            f"channel {int(bad[0]) + 1} has no spread (scale {float(scale[bad[0]])}); "
            "a fault-free series needs noise to calibrate on"
        )
