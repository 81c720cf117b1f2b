"""Wall times of ``fdi.fit`` and of running on a saved fit, printed as JSON.

On a shortened shipped scenario (``--duration`` s, every part fitted: its model
identified, its Kalman intensity calibrated, its detectors calibrated), in one
process with a new cache folder: the fit with a cold cache, the same fit from the
cache, ``Fitted.save`` and ``fdi.load_fitted`` (and the file's size), and
``fdi.simulate`` of one faulty run given the loaded fit, against ``simulate``
finding the fit in the cache itself; whether the two runs agree bit for bit.

    python benchmarks/fit.py [--scenario paper-feasible] [--duration 2]
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np


def _timed(f: Any) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = f()
    return out, round(time.perf_counter() - t0, 3)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenario", default="paper-feasible", help="shipped scenario name or path")
    p.add_argument("--duration", type=float, default=2.0, help="run length, s")
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["FDI_CACHE_DIR"] = str(Path(tmp) / "cache")
        import fdi

        s = fdi.Scenario.load(args.scenario).replace(duration=args.duration)
        s = s.replace(faults=(fdi.parse_fault(f"actuator_bias:joint=2,t={s.duration / 2},size=5"),))
        fitted, cold = _timed(lambda: fdi.fit(s))
        _, warm = _timed(lambda: fdi.fit(s))
        path, save = _timed(lambda: fitted.save(Path(tmp) / "fit.json"))
        loaded, load = _timed(lambda: fdi.load_fitted(path))
        given, sim_given = _timed(lambda: fdi.simulate(s, fitted=loaded))
        implicit, sim_cached = _timed(lambda: fdi.simulate(s))
        same = all(
            np.array_equal(getattr(given, n), getattr(implicit, n), equal_nan=True)
            for n in ("q", "residual", "d_hat", "nis")
        ) and [(e.time, e.kind, e.message) for e in given.events] == [
            (e.time, e.kind, e.message) for e in implicit.events
        ]
        result = {
            "scenario": args.scenario,
            "duration_s": args.duration,
            "model": fitted.provenance["model"]["source"],
            "intensity": fitted.intensity,
            "fit_cold_s": cold,
            "fit_cached_s": warm,
            "save_s": save,
            "load_s": load,
            "file_bytes": path.stat().st_size,
            "simulate_given_fit_s": sim_given,
            "simulate_cached_fit_s": sim_cached,
            "bit_for_bit": same,
        }
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
