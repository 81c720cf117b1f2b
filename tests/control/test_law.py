"""The PID law, written once: on arrays and on floats it gives the same bits."""

from __future__ import annotations

import numpy as np
import pytest

from fdi.control.law import ARRAYS, FLOATS, pid_law


def _inputs(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    x = {
        name: rng.normal(0, scale, n)
        for name, scale in (("e", 0.05), ("d", 0.5), ("tau_c", 20.0), ("integral", 30.0))
    }
    x["kp"] = rng.uniform(100, 2000, n)
    x["ki"] = rng.uniform(0, 5000, n)
    x["kd"] = rng.uniform(0, 80, n)
    x["lim"] = rng.uniform(20, 200, n)
    # Edge cases: zero errors of both signs, a saturated output, a NaN error.
    x["e"][:4] = [0.0, -0.0, 1.0, np.nan]
    return x


@pytest.mark.parametrize("clamping", [True, False])
@pytest.mark.parametrize("dt", [None, 1e-3])
@pytest.mark.parametrize("compensated", [True, False])
def test_the_law_on_floats_is_the_law_on_arrays_bit_for_bit(
    clamping: bool, dt: float | None, compensated: bool
) -> None:
    x = _inputs(64, seed=3)
    tau_c = x["tau_c"] if compensated else None
    tau, integral = pid_law(
        ARRAYS, x["e"], x["d"], x["kp"], x["ki"], x["kd"], dt, tau_c, x["integral"], x["lim"],
        clamping,
    )  # fmt: skip
    for i in range(64):
        t_i, i_i = pid_law(
            FLOATS,
            float(x["e"][i]),
            float(x["d"][i]),
            float(x["kp"][i]),
            float(x["ki"][i]),
            float(x["kd"][i]),
            dt,
            None if tau_c is None else float(tau_c[i]),
            float(x["integral"][i]),
            float(x["lim"][i]),
            clamping,
        )
        assert np.array([t_i, i_i]).tobytes() == np.array([tau[i], integral[i]]).tobytes(), i


def test_the_law_closed_form_and_its_clamp() -> None:
    # Unsaturated: tau = Kp e + Kd d + tau_c + I + Ki e dt ; I grows by Ki e dt.
    tau, integral = pid_law(FLOATS, 0.01, 0.2, 1000.0, 4000.0, 50.0, 1e-3, 1.0, 2.0, 100.0, True)
    assert tau == pytest.approx(10.0 + 10.0 + 1.0 + 2.0 + 0.04, rel=1e-14)
    assert integral == pytest.approx(2.04, rel=1e-14)
    # Saturated with the error pushing further out: the integral holds, the output clips.
    tau, integral = pid_law(FLOATS, 0.5, 0.0, 1000.0, 4000.0, 0.0, 1e-3, None, 2.0, 100.0, True)
    assert (tau, integral) == (100.0, 2.0)
    # Saturated, but the error pulls back: it integrates.
    tau, integral = pid_law(FLOATS, -0.01, 0.0, 1000.0, 4000.0, 0.0, 1e-3, None, 500.0, 100.0, True)
    assert tau == 100.0 and integral == pytest.approx(500.0 - 0.04, rel=1e-14)
    # Without clamping it winds up.
    _, integral = pid_law(FLOATS, 0.5, 0.0, 1000.0, 4000.0, 0.0, 1e-3, None, 2.0, 100.0, False)
    assert integral == pytest.approx(4.0, rel=1e-14)
