"""Where a cold UR5 ``fdi.simulate`` spends its CPU: the fit's stages and its batches, as JSON.

One process: ``import fdi``, then :func:`fdi.simulate` of ``ur5-nominal`` with one
actuator bias and a log. Run it with ``FDI_CACHE_DIR`` a new folder (the fit runs) and,
for a cold numba, ``NUMBA_CACHE_DIR`` a new folder. It prints wall and CPU seconds
(the process's CPU clock), the CPU seconds of each fit stage (identification, Kalman
intensity, the training motions' normalisation and calibration, the whole fit) and
every batch of fault-free copies the fit runs (rows, steps, CPU s).

    FDI_CACHE_DIR=$(mktemp -d) NUMBA_CACHE_DIR=$(mktemp -d) python benchmarks/cold.py
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # this checkout's fdi

T0, C0 = time.perf_counter(), time.process_time()
import fdi  # noqa: E402
import fdi.sim.fit  # noqa: E402
import fdi.sim.holdout  # noqa: E402
import fdi.sim.identification  # noqa: E402
import fdi.sim.training  # noqa: E402
from fdi.faults import parse_fault  # noqa: E402

FAULT = "actuator_bias:joint=2,t=4,size=5"
IMPORT_CPU = time.process_time() - C0
batches: list[dict[str, Any]] = []
stages: dict[str, float] = {}


def _count_batches(mod: Any) -> None:
    """Record each ``run_group`` call of ``mod``: its rows, steps and CPU seconds."""
    inner = mod.run_group

    def run_group(rows: Any, robots: Any) -> Any:
        c = time.process_time()
        result = inner(rows, robots)
        first = rows[0].scenario
        batches.append(
            {
                "module": mod.__name__,
                "first_row": first.name,
                "rows": len(rows),
                "steps": first.n_steps,
                "cpu_s": round(time.process_time() - c, 2),
            }
        )
        return result

    mod.run_group = run_group


def _time_stage(mod: Any, name: str, label: str) -> None:
    """Add the CPU seconds of each call of ``mod.name`` to ``stages[label]``."""
    inner = getattr(mod, name)

    def timed(*args: Any, **kwargs: Any) -> Any:
        c = time.process_time()
        try:
            return inner(*args, **kwargs)
        finally:
            stages[label] = round(stages.get(label, 0.0) + time.process_time() - c, 2)

    setattr(mod, name, timed)


def main() -> None:
    for mod in (fdi.sim.holdout, fdi.sim.training, fdi.sim.identification):
        _count_batches(mod)
    _time_stage(fdi.sim.identification, "fit_model", "identification")
    _time_stage(fdi.sim.fit, "resolve_intensity", "kalman_intensity")
    _time_stage(fdi.sim.fit, "fit_on_training", "training_normalisation_calibration")
    _time_stage(fdi.sim.fit, "_fit", "fit_total")
    s = fdi.Scenario.load("ur5-nominal")
    s = s.replace(faults=(*s.faults, parse_fault(FAULT, key="fault", source="benchmark")))
    with tempfile.TemporaryDirectory() as tmp:
        fdi.simulate(s, log_dir=tmp)
    report = {
        "call": f'fdi.simulate(ur5-nominal + "{FAULT}", log_dir=DIR)',
        "fdi": str(Path(fdi.__file__).parent),
        "wall_s": round(time.perf_counter() - T0, 2),
        "cpu_s": round(time.process_time() - C0, 2),
        "import_cpu_s": round(IMPORT_CPU, 2),
        "stages_cpu_s": stages,
        "batches": batches,
        "load_average_end": os.getloadavg()[0],
    }
    print(json.dumps(report))


if __name__ == "__main__":
    main()
