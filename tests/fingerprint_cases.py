"""The fixed set of scenarios whose outputs are fingerprinted (``tests/data/fingerprints.json``).

The redesign of the package must leave every array, event and metric of these runs
bit for bit as they were. To record the fingerprints anew, after a change that is
meant to alter outputs (and say so in its commit)::

    python tests/fingerprint_cases.py --write

and to record a new case, keeping the recorded ones::

    python tests/fingerprint_cases.py --add

The cases run with numpy's kernels above x86-64-v3 switched off (:data:`REFERENCE_ENV`):
the AVX-512 kernels of functions such as ``sin`` round differently in the last bit, and a
closed loop carries that into every array, so fingerprints recorded on one x86-64 machine
would not hold on another. ``--write``/``--add`` restart themselves under that setting, and
``--print CASE`` prints one case's fingerprints as JSON (the test runs it as a child process).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any

import numpy as np

import fdi

DATA = Path(__file__).parent / "data" / "fingerprints.json"

#: The environment the fingerprints are computed in: numpy's dispatch targets above
#: x86-64-v3 disabled (it must be set before numpy is imported; names a machine lacks are
#: ignored).
REFERENCE_ENV = {"NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}

#: Array attributes of a run, fingerprinted when present.
ARRAYS = (
    "t", "q", "v", "q_meas", "v_meas", "q_ref", "v_ref", "a_ref", "tau_cmd", "tau_applied",
    "gains", "ee_pos", "ee_ref", "labels", "residual", "d_hat", "d_std", "nis",
)  # fmt: skip


def cases() -> dict[str, list[fdi.Scenario]]:
    """Case name -> the scenarios simulated together (one ``fdi.simulate`` call).

    Every case runs on the ideal arm (the plant is the model), as when they were recorded,
    except ``arm2dof-true-arm``: the shipped base's true arm (drawn inertias, friction,
    actuator delay) without the diagnosis, recorded later to pin the plant's arithmetic.
    """
    nominal = fdi.Scenario.load("arm2dof-nominal").ideal().replace(duration=2.0)
    faults = tuple(
        fdi.parse_fault(s)
        for s in (
            "actuator_bias:joint=2,t=0.8,size=5",
            "sensor_drift:joint=1,t=1.2,duration=0.5,size=2",
            "sensor_dropout:joint=2,t=1.5,duration=0.05",
        )
    )
    payload = (fdi.parse_fault("payload:t=1.0,size=20"),)
    external = (fdi.parse_fault("external_step:joint=1,t=1.0,size=5"),)
    tol = dataclasses.replace(
        nominal.diagnosis,
        tolerance=dataclasses.replace(nominal.diagnosis.tolerance, adapt=True, compensate=True),
    )
    ur5 = fdi.Scenario.load("ur5-nominal").ideal().replace(duration=2.0)
    shipped = fdi.Scenario.load("arm2dof-nominal").replace(duration=2.0)
    true_arm = shipped.replace(diagnosis=dataclasses.replace(shipped.diagnosis, enabled=False))
    return {
        "paper-feasible": [fdi.Scenario.load("paper-feasible").ideal().replace(duration=1.0)],
        "arm2dof-faults": [
            nominal.replace(name="a-faults", faults=faults),
            nominal.replace(name="a-payload", seed=8, faults=payload),
            nominal.replace(name="a-free", seed=9),
        ],
        "arm2dof-tolerance": [nominal.replace(name="a-tol", faults=external, diagnosis=tol)],
        "ur5": [ur5.replace(faults=(fdi.parse_fault("actuator_bias:joint=3,t=1.5,size=5"),))],
        "arm2dof-true-arm": [
            true_arm.replace(name="t-free", seed=4),
            true_arm.replace(name="t-faults", faults=faults),
        ],
    }


def _digest(a: np.ndarray) -> str:
    a = np.ascontiguousarray(a)
    return hashlib.sha256(str(a.dtype).encode() + str(a.shape).encode() + a.tobytes()).hexdigest()


def _canon(x: Any) -> Any:
    """JSON-stable form: floats as their exact repr."""
    if isinstance(x, dict):
        return {str(k): _canon(v) for k, v in sorted(x.items(), key=lambda kv: str(kv[0]))}
    if isinstance(x, (list, tuple)):
        return [_canon(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return repr(float(x))
    if isinstance(x, (np.integer,)):
        return int(x)
    return x


def fingerprint(run: fdi.Run) -> dict[str, str]:
    """Name -> sha256 of each array, of the events and of the metrics of ``run``."""
    out = {}
    for name in ARRAYS:
        value = getattr(run, name, None)
        if value is not None:
            out[name] = _digest(np.asarray(value))
    # the joint by its index from 1 (0: none), as the events were recorded
    events = [
        [repr(e.time), e.kind, run.joint_number(e.joint), repr(e.value), e.message]
        for e in run.events
    ]
    out["events"] = hashlib.sha256(json.dumps(events).encode()).hexdigest()
    metrics = json.dumps(_canon(run.metrics), sort_keys=True)
    out["metrics"] = hashlib.sha256(metrics.encode()).hexdigest()
    return out


def compute(name: str) -> dict[str, dict[str, str]]:
    """Run name -> fingerprint, for every run of case ``name``."""
    runs = fdi.simulate(cases()[name])
    return {r.name: fingerprint(r) for r in runs}


def _in_reference_env() -> bool:
    """Whether this process was started with :data:`REFERENCE_ENV`."""
    return all(os.environ.get(k) == v for k, v in REFERENCE_ENV.items())


if __name__ == "__main__":
    usage = "usage: python tests/fingerprint_cases.py --write | --add | --print CASE"
    if not _in_reference_env():
        # numpy is imported already: start again with its AVX-512 kernels disabled
        os.execve(sys.executable, [sys.executable, *sys.argv], os.environ | REFERENCE_ENV)
    if sys.argv[1:2] == ["--print"]:
        if len(sys.argv) != 3 or sys.argv[2] not in cases():
            raise SystemExit(f"{usage}; CASE one of {', '.join(sorted(cases()))}")
        print(json.dumps(compute(sys.argv[2]), sort_keys=True))
        raise SystemExit(0)
    if sys.argv[1:] not in (["--write"], ["--add"]):
        raise SystemExit(usage)
    DATA.parent.mkdir(exist_ok=True)
    known = json.loads(DATA.read_text()) if sys.argv[1] == "--add" and DATA.exists() else {}
    # --add records the cases not recorded yet and keeps every recorded one as it is
    record = {c: known[c] if c in known else compute(c) for c in cases()}
    DATA.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")
    print(f"wrote {DATA}")
