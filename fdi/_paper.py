"""The controller comparison of ``fdi run``: the variants beside a fuzzy PID, and their figures.

A fuzzy-PID scenario runs beside the fixed PID of the same base gains. When it
runs the loop the design describes (diagnosed, and its fuzzy PID reads the
observer's estimate or its gains are adapted from the diagnosis, as the
``paper`` scenarios do), it also runs beside the other error-rate sources and
with and without the gains adapted from the diagnosis
(``[diagnosis.tolerance] adapt``), named by suffix:

=========================  ===============================================
``-pid``                   fixed PID (``-pid-adapt``: Kp, Ki boosted from the diagnosis)
``-fuzzy-measured``        fuzzy PID, ``ec = v_ref - v_meas``
``-fuzzy-observer``        fuzzy PID, ``ec = v_ref - v_hat`` (the observer's)
``-fuzzy-observer-e``      fuzzy PID, ``e`` and ``ec`` from the observer's estimate
=========================  ===============================================

each also with ``-adapt``; the variant equal to the scenario's own settings is
left out (the scenario's run, ``-fuzzy_pid``, is it).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from fdi.control import ControllerKind, SignalSource
from fdi.records import Run
from fdi.scenario import Scenario

__all__ = ["controller_variants", "write_adaptation_figures"]

_M, _O = SignalSource.MEASURED, SignalSource.OBSERVER
#: suffix -> (kind, error_rate, error)
_CONTROLLERS = {
    "pid": (ControllerKind.PID, _M, _M),
    "fuzzy-measured": (ControllerKind.FUZZY_PID, _M, _M),
    "fuzzy-observer": (ControllerKind.FUZZY_PID, _O, _M),
    "fuzzy-observer-e": (ControllerKind.FUZZY_PID, _O, _O),
}


def _diagnosed(base: Scenario) -> bool:
    from fdi.sim.prepare import diagnosis_enabled

    return diagnosis_enabled(base)


def controller_variants(base: Scenario) -> list[Scenario]:
    """The scenarios run beside the fuzzy-PID scenario ``base`` (see the module docstring)."""
    described = base.controller.uses_estimate or base.diagnosis.tolerance.adapt
    if not (described and _diagnosed(base)):
        fixed = dataclasses.replace(base.controller, kind=ControllerKind.PID)
        return [base.replace(name=f"{base.name}-pid", controller=fixed)]
    tol = base.diagnosis.tolerance
    own = (base.controller, tol.adapt)
    out = []
    for adapt in (False, True):
        for suffix, (kind, rate, error) in _CONTROLLERS.items():
            controller = dataclasses.replace(
                base.controller, kind=kind, error_rate=rate, error=error
            )
            if (controller, adapt) == own:
                continue
            diagnosis = dataclasses.replace(
                base.diagnosis, tolerance=dataclasses.replace(tol, adapt=adapt)
            )
            name = f"{base.name}-{suffix}" + ("-adapt" if adapt else "")
            out.append(base.replace(name=name, controller=controller, diagnosis=diagnosis))
    return out


def write_adaptation_figures(
    scenarios: Sequence[Scenario], runs: Mapping[str, Run], out_dir: str | Path
) -> list[Path]:
    """Per joint, ``adaptation_joint<j>.png``: the variants with the scenario's own adaptation.

    Each observer-rate run's error rate is drawn from the velocity estimate its
    controller read, as the run carries it (:attr:`fdi.records.Run.v_hat`, logged on
    ``/controller/estimate``).
    """
    from fdi.analysis.adaptation_figures import plot_adaptation
    from fdi.robot import Robot

    own = scenarios[0]
    adapt = own.diagnosis.tolerance.adapt
    chosen = [s for s in scenarios if s.diagnosis.tolerance.adapt == adapt and s.name in runs]
    nominal = Robot.load(own.robot)
    v_hat: dict[str, np.ndarray] = {}
    for s in chosen:
        estimate = runs[s.name].v_hat
        if estimate is not None:
            v_hat[s.name] = estimate
    named = {s.name: runs[s.name] for s in chosen}
    out = Path(out_dir)
    return [
        plot_adaptation(named, out / f"adaptation_joint{j}.png", joint=j, v_hat=v_hat)
        for j in range(1, nominal.nv + 1)
    ]
