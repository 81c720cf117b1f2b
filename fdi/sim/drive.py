"""The joint drives of a batch: delay, command low-pass and torque-rate limit (:mod:`fdi.drive`).

Per row and joint, from the controller's command to the drive's output ``tau_d``::

    u_k   = tau_cmd_{k-d}                                    delay (tau_cmd_0 before it)
    y_k   = y_{k-1} + α (u_k - y_{k-1})                      low-pass, α = 1 - exp(-2π f_c dt)
    tau_d = tau_d_{k-1} + clip(y_k - tau_d_{k-1}, -ρ dt, ρ dt)   rate limit ρ

Both filter stages start at the first command. A batch of a few joint values
(``batch * nv`` at most :data:`fdi.control._small.SMALL_BATCH`) runs the two stages
on Python floats: the same IEEE operations in the same order, so the same bits.
"""

from __future__ import annotations

import numpy as np

from fdi.control._small import SMALL_BATCH, Packer, is_plain

__all__ = ["CommandDelay", "Drive"]


class CommandDelay:
    """Per-row command ring buffer: the torque of step ``k`` is the command of ``k - d_b``.

    Before row ``b``'s first command has waited ``d_b`` periods, the drive passes
    the first command (it holds it; zero torque would drop the arm).
    """

    def __init__(self, delay: np.ndarray, nv: int) -> None:
        d = np.asarray(delay, dtype=np.intp)
        if d.ndim != 1 or (d < 0).any():
            raise ValueError(f"delay must be one whole number >= 0 per row, got {delay}")
        self._d = d
        self._size = int(d.max()) + 1
        self._buffer = np.empty((self._size, d.size, nv))
        self._rows = np.arange(d.size)
        self._uniform = bool((d == d[0]).all())
        self._k = 0

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        """Store the command of this step and return the torque that reaches the plant."""
        k, size = self._k, self._size
        if k == 0:
            self._buffer[...] = tau  # tau_{-j} = tau_0
        self._buffer[k % size] = tau
        self._k = k + 1
        if self._uniform:
            return self._buffer[(k - int(self._d[0])) % size]  # a view, used within the step
        return self._buffer[(k - self._d) % size, self._rows]


class Drive:
    """The drives of a batch (see the module docstring).

    Args:
        batch: Rows.
        nv: Joints.
        delay: Per row, control periods of delay ``(batch,)``, or ``None`` (none).
        alpha: Low-pass gain ``α`` per row ``(batch,)`` (1: no filter), or ``None``.
        rate: Torque-rate limit ``ρ`` per row and joint ``(batch, nv)``, N·m/s
            (``inf``: none), or ``None``.
        dt: Control period, s.
    """

    def __init__(
        self,
        batch: int,
        nv: int,
        *,
        dt: float,
        delay: np.ndarray | None = None,
        alpha: np.ndarray | None = None,
        rate: np.ndarray | None = None,
    ) -> None:
        self._delay = None if delay is None or not np.any(delay) else CommandDelay(delay, nv)
        self._alpha = None
        if alpha is not None and np.any(np.asarray(alpha) != 1.0):
            self._alpha = np.array(np.broadcast_to(np.asarray(alpha)[:, None], (batch, nv)))
        self._step = None
        if rate is not None and np.isfinite(rate).any():
            r = np.array(np.broadcast_to(rate, (batch, nv)), dtype=float)
            self._step = np.where(np.isfinite(r), r * dt, np.finfo(float).max)
            self._neg_step = -self._step
        self._y = np.empty((batch, nv))
        self._out = np.empty((batch, nv))
        self._work = np.empty((batch, nv))
        self._started = False
        self._shape = (batch, nv)
        self._small: tuple[list[float] | None, list[float] | None, list[float] | None] | None
        self._small = None
        if batch * nv <= SMALL_BATCH:
            self._pack = Packer(batch * nv)
            self._small = (
                None if self._alpha is None else self._alpha.ravel().tolist(),
                None if self._step is None else self._step.ravel().tolist(),
                None if self._step is None else self._neg_step.ravel().tolist(),
            )

    @property
    def passes_through(self) -> bool:
        """Whether the drive returns the command unchanged."""
        return self._delay is None and self._alpha is None and self._step is None

    def __call__(self, tau_cmd: np.ndarray) -> np.ndarray:
        """The output ``tau_d (batch, nv)`` for this step's command (valid until the next)."""
        u = tau_cmd if self._delay is None else self._delay(tau_cmd)
        if not self._started:
            self._y[...] = u
            self._out[...] = u
            self._started = True
        if self._small is not None and is_plain(u, self._shape):
            return self._small_step(u.ravel().tolist(), *self._small)
        if self._alpha is not None:
            # y_k = y_{k-1} + α (u_k - y_{k-1})
            np.subtract(u, self._y, out=self._work)
            np.multiply(self._work, self._alpha, out=self._work)
            np.add(self._y, self._work, out=self._y)
            u = self._y
        if self._step is None:
            np.copyto(self._out, u)
            return self._out
        # tau_d = tau_d_{k-1} + clip(y_k - tau_d_{k-1}, -ρ dt, ρ dt)
        np.subtract(u, self._out, out=self._work)
        np.clip(self._work, self._neg_step, self._step, out=self._work)
        np.add(self._out, self._work, out=self._out)
        return self._out

    def _small_step(
        self,
        u: list[float],
        alpha: list[float] | None,
        step: list[float] | None,
        neg_step: list[float] | None,
    ) -> np.ndarray:
        """:meth:`__call__`'s two stages on the floats ``u`` of a small batch."""
        if alpha is not None:
            # y_k = y_{k-1} + α (u_k - y_{k-1})
            y = self._y.ravel().tolist()
            u = [y_j + (u_j - y_j) * a_j for y_j, u_j, a_j in zip(y, u, alpha, strict=True)]
            self._pack.into(self._y, u)
        if step is None or neg_step is None:
            self._pack.into(self._out, u)
            return self._out
        # tau_d = tau_d_{k-1} + clip(y_k - tau_d_{k-1}, -ρ dt, ρ dt)
        out = self._out.ravel().tolist()
        for j, (o, y_j, lo, hi) in enumerate(zip(out, u, neg_step, step, strict=True)):
            w = y_j - o
            # np.clip's float rule: min(max(w, lo), hi), a NaN w kept, ties to the bound
            if not (w > lo or w != w):
                w = lo
            if not (w < hi or w != w):
                w = hi
            out[j] = o + w
        self._pack.into(self._out, out)
        return self._out
