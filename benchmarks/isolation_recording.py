"""``fdi diagnose`` on recordings of an arm the model does not match: class decisions (JSON).

Two sources of recordings (``--source``):

``independent`` (default): an arm2dof simulated outside the toolkit, in continuous
time (``scipy.integrate.solve_ivp``, LSODA to 1e-7 relative, on Pinocchio's ABA):
the URDF's links with the tool link 10 % heavier, viscous, Coulomb, Stribeck
(stiction 30 % above Coulomb, 0.1 rad/s; tanh width 0.05 rad/s) and an asymmetric offset friction, a
continuous computed-torque controller on the URDF model tracking sines in joint
space; the effort recorded is the controller's torque with 0.2 % of effort of noise,
positions and velocities carry 2e-5 rad and 1e-3 rad/s of noise.

``toolkit``: the shipped ``arm2dof-nominal`` arm (its true arm has inertial errors, Stribeck,
offset and load-dependent friction, a drive low-pass and rate limit, a one-period
delay and motor-current torque sensing: none of which the identified model has)
is simulated at 1 kHz; its measured joint states and measured torque are
sampled at an irregular 500 Hz (each message at ``2 ms i`` plus a uniform jitter
of ±150 µs, values interpolated there, 1 % of the messages dropped) and written
as bags (:func:`ros2_read.write_joint_states`). A fault-free 30 s recording is the
nominal one; each faulty 10 s recording carries one fault from 5 s to 6 s (an
external step of ``--step`` N·m, 4 by default, or an actuator bias of the same
size, or a 1 mrad sensor bias) on each joint (the same in both sources). ``fdi
diagnose`` runs on every one and the first isolation after the onset is printed:
class, joint, confidence, margin and whether it was reported low confidence.

Run: ``PYTHONPATH=. python benchmarks/isolation_recording.py [--seeds 3] [--source toolkit]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from operation import _commit
from ros2_read import STAMP0, write_joint_states

import fdi
from fdi.ros2.diagnose import diagnose

RATE = 500.0
JITTER = 150e-6
DROP = 0.01
ONSET, END = 5.0, 6.0


def stamps(duration: float, rng: np.random.Generator) -> np.ndarray:
    """Irregular 500 Hz sample times in ``[0, duration]``, s: jitter, 1 % dropped."""
    n = int(duration * RATE)
    t = np.arange(n) / RATE + rng.uniform(-JITTER, JITTER, n)
    keep = (rng.random(n) >= DROP) & (t >= 0) & (t <= duration)
    return t[keep]


def write(
    folder: Path,
    names: Sequence[str],
    t: np.ndarray,
    series: Sequence[np.ndarray],
    rng: np.random.Generator,
) -> Path:
    """``q, v, tau`` sampled at ``t`` as a bag folder."""
    q, v, tau = series
    ns = STAMP0 + np.round(t * 1e9).astype(np.int64)
    write_joint_states(folder, list(names), ns, q, v, tau, rng)
    return folder


def bag(run: fdi.Run, folder: Path, seed: int) -> Path:
    """``run``'s measured state and torque sampled at an irregular 500 Hz, as a bag folder."""
    rng = np.random.default_rng(seed)
    t = stamps(float(run.t[-1]), rng)

    def at(x: np.ndarray) -> np.ndarray:
        return np.stack([np.interp(t, run.t, x[:, j]) for j in range(x.shape[1])], axis=1)

    tau = run.tau_meas if run.tau_meas is not None else run.tau_applied
    return write(folder, run.joint_names, t, (at(run.q_meas), at(run.v_meas), at(tau)), rng)


class Independent:
    """The arm2dof in continuous time, outside the toolkit's simulator (module docstring)."""

    def __init__(self) -> None:
        import pinocchio as pin

        self.pin = pin
        robot = fdi.Robot.load("arm2dof")
        self.names = robot.joint_names
        self.nominal = robot.model
        self.true = robot.model.copy()
        tool = self.true.inertias[self.true.njoints - 1]
        self.true.inertias[self.true.njoints - 1] = pin.Inertia(
            1.1 * tool.mass, tool.lever, 1.1 * tool.inertia
        )
        self.data_n, self.data_t = self.nominal.createData(), self.true.createData()
        effort = np.asarray(robot.effort_max, dtype=np.float64)
        self.effort = effort
        self.viscous = 0.05 * effort  # N·m·s/rad
        self.coulomb = 0.04 * effort  # N·m
        self.stribeck = 0.3 * self.coulomb  # N·m above Coulomb at rest
        self.offset = np.array([-0.002, 0.0015]) * effort  # N·m
        self.kp, self.kd = np.array([2500.0, 2500.0]), np.array([100.0, 100.0])  # 1/s², 1/s

    def reference(self, t: float) -> tuple[np.ndarray, ...]:
        """``q, v, a`` of the sines the controller tracks."""
        w = np.array([0.8, 1.1])
        ph = np.array([0.0, 1.0])
        amp = np.array([0.25, 0.2])
        q0 = np.array([0.35, -0.65])
        arg = w * t + ph
        return q0 + amp * np.sin(arg), amp * w * np.cos(arg), -amp * w * w * np.sin(arg)

    def control(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Computed torque on the URDF model: ``rnea(q, v, a_r + Kp e + Kd de)``."""
        qr, vr, ar = self.reference(t)
        a = ar + self.kp * (qr - q) + self.kd * (vr - v)
        tau = self.pin.rnea(self.nominal, self.data_n, q, v, a)
        return np.clip(np.asarray(tau), -self.effort, self.effort)

    def friction(self, v: np.ndarray) -> np.ndarray:
        """Viscous + Coulomb + Stribeck + offset, N·m."""
        return (
            self.viscous * v
            + (self.coulomb + self.stribeck * np.exp(-((v / 0.1) ** 2))) * np.tanh(v / 0.05)
            + self.offset
        )

    def run(
        self, duration: float, fault: fdi.FaultSpec | None, seed: int, t: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """Measured ``q, v, tau`` at the times ``t`` of one run with ``fault`` (or none)."""
        from scipy.integrate import solve_ivp

        nv = 2

        def extra(time: float, tau: np.ndarray) -> np.ndarray:
            d = np.zeros(nv)
            if fault is None or not ONSET <= time < (fault.t + (fault.duration or 1e9)):
                return d
            j = int(fault.joint) - 1
            if fault.type == "external_step":
                d[j] = fault.size
            elif fault.type == "actuator_bias":
                d[j] = fault.size
            return d

        def rhs(time: float, x: np.ndarray) -> np.ndarray:
            q, v = x[:nv], x[nv:]
            tau = self.control(time, q, v)
            total = tau + extra(time, tau) - self.friction(v)
            a = self.pin.aba(self.true, self.data_t, q, v, total)
            return np.concatenate([v, a])

        qr, vr, _ = self.reference(0.0)
        sol = solve_ivp(
            rhs,
            (0.0, duration),
            np.concatenate([qr, vr]),
            t_eval=t,
            method="LSODA",
            rtol=1e-7,
            atol=1e-9,
            max_step=2e-3,
        )
        q, v = sol.y[:nv].T, sol.y[nv:].T
        tau = np.array([self.control(float(s), a, b) for s, a, b in zip(t, q, v, strict=True)])
        rng = np.random.default_rng(seed)
        if fault is not None and fault.type == "sensor_bias":
            q[t >= fault.t, int(fault.joint) - 1] += fault.size
        q = q + rng.normal(0.0, 2e-5, q.shape)
        v = v + rng.normal(0.0, 1e-3, v.shape)
        tau = tau + rng.normal(0.0, 0.002 * self.effort, tau.shape)
        return q, v, tau


def faults(step: float) -> list[tuple[str, str]]:
    """``(label, fault text)`` of each faulty recording."""
    out = []
    for j in (1, 2):
        for kind, size in (("external_step", step), ("actuator_bias", step)):
            out.append((kind, f"{kind}:t={ONSET},size={size},joint={j},duration={END - ONSET}"))
        out.append(("sensor_bias", f"sensor_bias:t={ONSET},size=0.001,joint={j}"))
    return out


def recordings(source: str, seeds: int, step: float, root: Path) -> Iterator[tuple[int, str, Path]]:
    """The nominal bag first (seed -1, text ""), then ``(seed, fault text, bag)`` per fault."""
    specs = [(100 + s, text) for s in range(seeds) for _, text in faults(step)]
    if source == "independent":
        arm = Independent()
        rng = np.random.default_rng(21)
        t = stamps(30.0, rng)
        yield -1, "", write(root / "nominal", arm.names, t, arm.run(30.0, None, 21, t), rng)
        for i, (seed, text) in enumerate(specs):
            rng = np.random.default_rng(seed)
            t = stamps(10.0, rng)
            series = arm.run(10.0, fdi.parse_fault(text), seed, t)
            yield seed, text, write(root / f"f{i}", arm.names, t, series, rng)
        return
    base = fdi.Scenario.load("arm2dof-nominal")
    base = base.replace(diagnosis=dataclasses.replace(base.diagnosis, enabled=False))
    healthy = fdi.simulate(base.replace(name="healthy", seed=21, duration=30.0))
    yield -1, "", bag(healthy, root / "nominal", 1)
    scen = [
        base.replace(name=f"f{i}", seed=seed, faults=(fdi.parse_fault(text),))
        for i, (seed, text) in enumerate(specs)
    ]
    for i, ((seed, text), sim) in enumerate(zip(specs, fdi.simulate(scen), strict=True)):
        yield seed, text, bag(sim, root / f"f{i}", 10 + i)


def run(source: str, seeds: int, step: float) -> dict[str, Any]:
    """Simulate, record, diagnose; the JSON report."""
    t0 = time.perf_counter()
    commit = _commit()
    out: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        made = recordings(source, seeds, step, Path(tmp))
        _, _, nominal = next(made)
        for seed, text, path in made:
            res = diagnose(path, "arm2dof", nominal=nominal)
            iso = next((x for x in res.isolations if x.time >= ONSET), None)
            fault = fdi.parse_fault(text)
            out.append(
                dict(
                    fault=text,
                    seed=seed,
                    true_class=fault.fault_class.value,
                    true_joint=fault.joint,
                    detected=iso is not None,
                    isolated_class=None
                    if iso is None or iso.fault_class is None
                    else iso.fault_class.value,
                    isolated_joint=None if iso is None else iso.joint,
                    confidence=None if iso is None else round(iso.confidence, 3),
                    margin=None if iso is None else round(getattr(iso, "margin", 0.0), 3),
                    low_confidence=None
                    if iso is None
                    else bool(getattr(iso, "low_confidence", False)),
                    false_before_onset=sum(
                        e.time < ONSET and e.time > 1.0 for e in res.detections.events
                    ),
                    explanation=None if iso is None else iso.explanation,
                )
            )
    return {
        "benchmark": "isolation_recording",
        "commit": commit,
        "command": " ".join(["python", *sys.argv]),
        "source": source,
        "recordings": out,
        "wall_s": round(time.perf_counter() - t0, 1),
    }


def main(argv: Sequence[str] | None = None) -> None:
    """Run the benchmark and print the JSON."""
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1, help="recordings per fault")
    parser.add_argument("--step", type=float, default=4.0, help="N·m of the torque faults")
    parser.add_argument("--source", default="independent", choices=["independent", "toolkit"])
    args = parser.parse_args(argv)
    print(json.dumps(run(args.source, args.seeds, args.step), indent=1))


if __name__ == "__main__":
    main()
