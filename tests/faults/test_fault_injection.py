"""Every fault type on arm2dof: its effect in the series, its labels, and a detection.

One batch (one ``simulate`` call) of short ``arm2dof-nominal`` runs (the plain
residual evaluation), one fault each at 1.5 s for 0.5 s (the impulse 50 ms), sizes from
:func:`fdi.faults.sizing.fault_size` at 5 % (the saturation limit at about half
the peak command instead: 5 % off the effort limit is never reached here).
Effects are checked against what the fault's definition says: the actuator
map ``tau_applied = f(tau_cmd)``, the sensor map ``q_meas = h(q)``, and for
torques on the plant the momentum residual against the torque filtered like
the observer (``r_k = r_{k-1} + K dt (tau_ext,k-1 - r_{k-1})`` on an exact
model).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import fdi
from fdi.faults import FaultClass, FaultSpec, FaultType
from fdi.faults.sizing import fault_size
from fdi.faults.spec import fault_kind, fault_types
from fdi.isolate import observer_filter

T0, LENGTH, RUN = 1.5, 0.5, 2.5  # s
DT = 1e-3
K0, K1 = round(T0 / DT), round((T0 + LENGTH) / DT)
L1, L2 = 0.5, 0.3  # link lengths of arm2dof, m
SATURATION = {1: 15.0, 2: 1.0}  # N m, about half the peak command of each joint
SENSOR_TOL = 2e-4  # rad: 17-bit quantisation (4.8e-5) plus 5 sigma of the 2e-5 rad noise

_T = FaultType
CASES = [(ft, None) if ft == _T.PAYLOAD else (ft, j) for ft in fault_types() for j in (1, 2)]
CASES = list(dict.fromkeys(CASES))


def _spec(ft: FaultType, joint: int | None, robot: fdi.Robot) -> FaultSpec:
    kw: dict = {"type": ft, "t": T0, "duration": 0.05 if ft == _T.EXTERNAL_IMPULSE else LENGTH}
    size = fault_size(ft, 0.05, robot, joint)
    if joint is not None:
        kw["joint"] = joint
    if ft == _T.ACTUATOR_SATURATION:
        size = SATURATION[joint]
    if ft == _T.FRICTION:
        kw["viscous"] = size
    elif size is not None:
        kw["size"] = size
    if ft == _T.EXTERNAL_SINE:
        kw["frequency"] = 2.0
    if ft == _T.COLLISION:
        kw["point"] = (L1 if joint == 1 else L2, 0.0, 0.0)  # the link's far end
        kw["direction"] = (0.0, 0.0, 1.0)  # straight up
    return FaultSpec(**kw)


def _name(ft: FaultType, joint: int | None) -> str:
    return f"{ft}-j{joint or 0}"


@pytest.fixture(scope="module")
def runs() -> dict[str, tuple[FaultSpec, fdi.Run]]:
    robot = fdi.Robot.load("arm2dof")
    base = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=RUN)
    # the momentum residual as the observer gives it: the plain evaluation (the shipped
    # normalisation divides it by its motion spread, the re-basing corrects it)
    base = base.replace(diagnosis=base.diagnosis.plain())
    specs = {_name(ft, j): _spec(ft, j, robot) for ft, j in CASES}
    scenarios = [base.replace(name=n, faults=(s,)) for n, s in specs.items()]
    return {r.name: (specs[r.name], r) for r in fdi.simulate(scenarios)}


def _torque(ft: FaultType, spec: FaultSpec, run: fdi.Run, robot: fdi.Robot) -> np.ndarray:
    """The torque the fault adds to the plant, per step and joint, N m."""
    n = run.n_steps
    tau = np.zeros((n, run.nv))
    j = None if spec.joint is None else int(spec.joint) - 1
    k1 = K0 + round(spec.duration / DT)
    if ft == _T.EXTERNAL_STEP:
        tau[K0:k1, j] = spec.size
    elif ft == _T.EXTERNAL_SINE:
        tt = run.t[K0:k1] - T0
        tau[K0:k1, j] = spec.size * np.sin(2 * math.pi * spec.frequency * tt)
    elif ft == _T.EXTERNAL_IMPULSE:
        m = k1 - K0
        tau[K0:k1, j] = spec.size * np.sin(math.pi * (np.arange(m) + 0.5) / m)
    elif ft == _T.COLLISION:
        q1, q12 = run.q[K0:k1, 0], run.q[K0:k1].sum(axis=1)
        # upward force F at the elbow (joint 1) or tool (joint 2): tau = J_p^T F
        if spec.joint == 1:
            tau[K0:k1, 0] = spec.size * L1 * np.cos(q1)
        else:
            tau[K0:k1, 0] = spec.size * (L1 * np.cos(q1) + L2 * np.cos(q12))
            tau[K0:k1, 1] = spec.size * L2 * np.cos(q12)
    elif ft == _T.PAYLOAD:
        jac = robot.jacobian(run.q[K0:k1])[:, :3, :]
        g0 = np.array([0.0, 0.0, -9.81])
        qdd = (run.v[K0 + 1 : k1 + 1] - run.v[K0:k1]) / DT  # semi-implicit Euler
        acc = np.einsum("kij,kj->ki", jac, qdd)  # a = J_p qdd (J_p' v left out)
        tau[K0:k1] = spec.size * np.einsum("kij,ki->kj", jac, g0 - acc)  # dm J_p^T (g0 - a)
    elif ft == _T.FRICTION:
        tau[K0:k1, j] = -spec.viscous * run.v[K0:k1, j]  # -b v
    return tau


@pytest.mark.parametrize(("ft", "joint"), CASES, ids=[_name(*c) for c in CASES])
def test_fault_effect_labels_and_detection(runs, ft: FaultType, joint: int | None) -> None:
    spec, run = runs[_name(ft, joint)]
    assert run.status == "ok"
    k1 = K0 + round(spec.duration / DT)
    j = 0 if joint is None else joint - 1
    inside, outside = slice(K0, k1), np.r_[0:K0, k1 : run.n_steps]

    # labels: the fault's code exactly in its window, on the joints it acts on
    acts_on = {_T.PAYLOAD: [0, 1], _T.COLLISION: list(range(j + 1))}.get(ft, [j])
    expected = np.zeros_like(run.labels)
    expected[K0:k1, acts_on] = fault_kind(ft).code
    np.testing.assert_array_equal(run.labels, expected)

    # the effect in the series
    cmd, app = run.tau_cmd[:, j], run.tau_applied[:, j]
    err = run.q_meas[:, j] - run.q[:, j]
    if fault_kind(ft).fault_class is FaultClass.ACTUATOR:
        np.testing.assert_array_equal(run.tau_applied[:, 1 - j], run.tau_cmd[:, 1 - j])
        np.testing.assert_allclose(app[outside], cmd[outside], atol=1e-12)
    if ft == _T.ACTUATOR_BIAS:
        np.testing.assert_allclose(app[inside] - cmd[inside], spec.size, rtol=1e-12)
    elif ft == _T.LOSS_OF_EFFECTIVENESS:
        np.testing.assert_allclose(app[inside], (1 - spec.size) * cmd[inside], rtol=1e-12)
    elif ft == _T.ACTUATOR_STUCK:
        assert np.ptp(app[inside]) == 0.0 and np.ptp(cmd[inside]) > 0.1
    elif ft == _T.ACTUATOR_SATURATION:
        np.testing.assert_allclose(app[inside], np.clip(cmd[inside], -spec.size, spec.size))
        assert (np.abs(cmd[inside]) > spec.size + 0.1).mean() > 0.5
    elif fault_kind(ft).fault_class is FaultClass.SENSOR:
        assert np.abs(err[outside]).max() < SENSOR_TOL
        tt = run.t[inside] - T0
        if ft == _T.SENSOR_BIAS:
            np.testing.assert_allclose(err[inside], spec.size, atol=SENSOR_TOL)
        elif ft == _T.SENSOR_DRIFT:
            np.testing.assert_allclose(err[inside], spec.size * tt, atol=SENSOR_TOL)
        elif ft == _T.SENSOR_FREEZE:
            assert np.ptp(run.q_meas[inside, j]) == 0.0 and np.ptp(run.q[inside, j]) > 1e-2
        elif ft == _T.SENSOR_NOISE:
            assert np.std(err[inside]) == pytest.approx(spec.size, rel=0.15)
        elif ft == _T.SENSOR_DROPOUT:
            assert np.isnan(run.q_meas[inside, j]).all()
            assert (
                np.isfinite(run.q_meas[outside]).all() and np.isfinite(run.q_meas[:, 1 - j]).all()
            )
        elif ft == _T.SENSOR_GAIN:
            np.testing.assert_allclose(err[inside], spec.size * run.q[inside, j], atol=SENSOR_TOL)
    else:
        # torques on the plant: the residual follows them through the observer's filter
        robot = fdi.Robot.load("arm2dof")
        tau = _torque(ft, spec, run, robot)
        expected_r = observer_filter(tau, 100.0 * DT)
        seen = slice(K0, min(k1 + 100, run.n_steps))
        scale = np.abs(tau).max()
        assert scale > 0
        tol = 0.05
        noise = np.std(run.residual[K0 - 500 : K0], axis=0)  # healthy residual, per joint
        gap = np.abs(run.residual[seen] - expected_r[seen])
        assert (gap <= tol * scale + 6.0 * noise).all(), (gap.max(axis=0), scale, noise)

    # at least one detector fires inside the window
    detected = {name: d["detected"][0] for name, d in run.metrics["detectors"].items()}
    assert any(detected.values()), detected
    assert run.metrics["diagnosis"][0]["detected"]
