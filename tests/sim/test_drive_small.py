"""The drive's float path for small batches equals its numpy path bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from fdi.control._small import SMALL_BATCH
from fdi.sim.drive import Drive

DT = 1e-3
ROWS = 5  # 5 rows x 2 joints > SMALL_BATCH: the numpy path


def _commands(seed: int, steps: int) -> np.ndarray:
    """Commands ``(steps, 2)`` N·m: steps past the rate limit, a NaN, a repeated value, zeros."""
    rng = np.random.default_rng(seed)
    u = rng.normal(0.0, 20.0, (steps, 2))
    u[10] = np.nan  # a lost command passes through both stages as NaN
    u[20:25] = u[19]  # held: the filter converges, the rate stage ties
    u[30] = 0.0
    u[31] = -0.0
    return u


def _run(drive: Drive, u: np.ndarray, rows: int) -> np.ndarray:
    return np.array([drive(np.tile(u_k, (rows, 1))).copy() for u_k in u])


@pytest.mark.parametrize(
    ("delay", "alpha", "rate"),
    [
        (None, 0.4665, (3290.0, 1041.0)),  # the arm2dof drive: low-pass and rate limit
        (3, 0.2, (1000.0, np.inf)),  # a delay, one joint without a rate limit
        (None, None, (500.0, 20.0)),  # the rate limit alone
        (2, 0.7, None),  # the low-pass alone
    ],
)
def test_one_row_equals_the_numpy_path_of_a_larger_batch_bit_for_bit(
    delay: int | None, alpha: float | None, rate: tuple[float, float] | None
) -> None:
    assert ROWS * 2 > SMALL_BATCH >= 2

    def make(rows: int) -> Drive:
        return Drive(
            rows,
            2,
            dt=DT,
            delay=None if delay is None else np.full(rows, delay),
            alpha=None if alpha is None else np.full(rows, alpha),
            rate=None if rate is None else np.tile(rate, (rows, 1)),
        )

    u = _commands(7, 200)
    small = _run(make(1), u, 1)[:, 0]
    big = _run(make(ROWS), u, ROWS)
    # the same bits (NaN payloads and signed zeros included), in every row of the batch
    for row in range(ROWS):
        assert small.tobytes() == big[:, row].tobytes()
    # the rate stage moved by exactly rho dt on a jump larger than that
    if rate is not None and alpha is None and delay is None:
        jump = np.abs(np.diff(small[:10, 1]))
        assert jump.max() == pytest.approx(20.0 * DT, rel=1e-12)
