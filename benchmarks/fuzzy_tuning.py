"""Tuning the fuzzy PID against the fixed PID on paper-feasible: picked on one set, held out.

Prints JSON. The sweep runs the described loop of ``paper-feasible`` (the
diagnosis on, gains adapted from it) with every setting of :data:`GRID`:

- ``scale_pi``: the rule base's output scale of ``dKp`` and ``dKi``
  (``dK = out · scale · K0``; shipped ``liu7x7``: 0.15),
- ``scale_d``: the output scale of ``dKd`` (0: ``Kd`` stays at ``Kd0``),
- ``e_range``, ``ec_range``: the error (rad) and error rate (rad/s) at the
  input universe's edge (shipped: 0.05 rad, 0.5 rad/s),
- ``source``: what the inference reads, ``measured`` (``e``, ``ec`` from the
  sensors), ``observer`` (``ec = v_ref - v_hat``) or ``observer-e`` (``e`` and
  ``ec`` from the estimate; :mod:`fdi.sim.estimate`),

and the fixed PID of the same base gains in the same loop. The best setting
is the one of least mean Cartesian RMSE over the run on the *pick* set
(:data:`PICK`: seeds 1-3, the shipped disturbances); ties go to the first in
grid order. Then the best setting and the fixed PID run on the *held-out* set
(:data:`HELD_OUT`: seeds 101-110, other disturbance sizes and times, never
looked at by the pick), and the report gives per metric the mean of each and
of their paired difference (fuzzy - fixed) over seeds with its 95 % interval
(Student t over the seeds). Metrics: Cartesian RMSE over the run and away from
the disturbances, peak error, recovery after each disturbance (a run that
does not settle within its window counts as the window's length after the end) and the gain
jitter of :mod:`fdi.analysis.gain_jitter`.

The runs are lockstep batches of ``fdi.simulate`` (one per setting and set),
one process, on the base scenario's true arm. Its diagnosis is set up once, on
fault-free copies of the base scenario (the shipped loop): the observers' model
identified (``diagnosis.model = "identified"``), the Kalman intensity fitted
(``"calibrated"``) and the detectors calibrated; every setting then runs on that
model, intensity and calibration set.

Usage: ``python benchmarks/fuzzy_tuning.py [--duration 3.0] [--quick] [--out FILE]``
(``--quick``: a four-setting grid and two seeds per set, for a smoke test).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import math
import platform
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

import fdi
from fdi._data import data_dir
from fdi.analysis.gain_jitter import gain_jitter
from fdi.control import ControllerKind, SignalSource

#: The sweep: parameter -> values, crossed in this order.
GRID: dict[str, tuple[Any, ...]] = {
    "scale_pi": (0.05, 0.10, 0.15),
    "scale_d": (0.0, 0.15),
    "e_range": (0.05, 0.1),
    "ec_range": (0.5, 1.0),
    "source": ("measured", "observer", "observer-e"),
}
#: A grid of four settings for ``--quick``.
QUICK_GRID: dict[str, tuple[Any, ...]] = {
    "scale_pi": (0.05, 0.15),
    "scale_d": (0.15,),
    "e_range": (0.05,),
    "ec_range": (0.5,),
    "source": ("measured", "observer"),
}


@dataclasses.dataclass(frozen=True)
class EvalSet:
    """Seeds and disturbances (point, onset s, size) of one evaluation set."""

    name: str
    seeds: tuple[int, ...]
    disturbances: tuple[tuple[str, float, float], ...]


#: Where the setting is picked: the shipped disturbances of paper-feasible.
PICK = EvalSet(
    "pick",
    (1, 2, 3),
    (("reference", 0.15, 0.01), ("actuator", 0.25, -10.0), ("sensor", 0.35, -0.01)),
)
#: Where it is judged: new seeds, other sizes and times (never seen by the pick).
HELD_OUT = EvalSet(
    "held_out",
    tuple(range(101, 111)),
    (("reference", 0.20, -0.015), ("actuator", 0.32, 6.0), ("sensor", 0.45, 0.006)),
)


@dataclasses.dataclass(frozen=True)
class Setting:
    """One point of the grid."""

    scale_pi: float
    scale_d: float
    e_range: float
    ec_range: float
    source: str

    @property
    def label(self) -> str:
        """A name for the setting."""
        return (
            f"s{self.scale_pi:g}-d{self.scale_d:g}-e{self.e_range:g}-ec{self.ec_range:g}-"
            f"{self.source}"
        )


def settings(grid: dict[str, tuple[Any, ...]] = GRID) -> list[Setting]:
    """Every setting of ``grid``, in grid order."""
    return [Setting(*values) for values in itertools.product(*grid.values())]


def split(quick: bool = False) -> tuple[EvalSet, EvalSet]:
    """The pick and held-out sets (fixed; ``quick`` keeps the first two seeds of each)."""
    if not quick:
        return PICK, HELD_OUT
    return (
        dataclasses.replace(PICK, seeds=PICK.seeds[:2]),
        dataclasses.replace(HELD_OUT, seeds=HELD_OUT.seeds[:2]),
    )


def pick_best(scores: dict[str, float]) -> str:
    """The label of least score; ties go to the first in ``scores``' order."""
    best, best_score = "", math.inf
    for label, s in scores.items():
        if s < best_score:
            best, best_score = label, s
    return best


def interval95(x: np.ndarray) -> dict[str, float]:
    """Mean of ``x`` over seeds and its 95 % Student-t interval."""
    from scipy import stats

    x = np.asarray(x, dtype=float)
    n, mean = x.size, float(np.mean(x))
    if n < 2:
        return {"mean": mean, "lo": math.nan, "hi": math.nan, "n": n}
    half = float(stats.t.ppf(0.975, n - 1) * np.std(x, ddof=1) / math.sqrt(n))
    return {"mean": mean, "lo": mean - half, "hi": mean + half, "n": n}


def rule_base_file(setting: Setting, folder: Path) -> Path:
    """The shipped ``liu7x7`` with the setting's output scales, written into ``folder``."""
    text = (data_dir("control") / "liu7x7.toml").read_text()
    text = re.sub(r'^name = ".*"$', f'name = "liu7x7-{setting.label}"', text, count=1, flags=re.M)
    for table, scale in (
        ("kp", setting.scale_pi),
        ("ki", setting.scale_pi),
        ("kd", setting.scale_d),
    ):
        text = re.sub(rf"(\[{table}\]\nscale = )[0-9.]+", rf"\g<1>{scale!r}", text, count=1)
    path = folder / f"{setting.label}.toml"
    path.write_text(text)
    return path


def _sources(source: str) -> tuple[SignalSource, SignalSource]:
    obs, meas = SignalSource.OBSERVER, SignalSource.MEASURED
    return {"measured": (meas, meas), "observer": (obs, meas), "observer-e": (obs, obs)}[source]


def scenarios(
    base: fdi.Scenario, setting: Setting | None, evals: EvalSet, folder: Path
) -> list[fdi.Scenario]:
    """The runs of ``setting`` (``None``: the fixed PID) on ``evals``."""
    if setting is None:
        controller = dataclasses.replace(
            base.controller, kind=ControllerKind.PID, error_rate=SignalSource.MEASURED
        )
        label = "fixed-pid"
    else:
        rate, error = _sources(setting.source)
        controller = dataclasses.replace(
            base.controller,
            kind=ControllerKind.FUZZY_PID,
            rules=str(rule_base_file(setting, folder)),
            e_range=setting.e_range,
            ec_range=setting.ec_range,
            error_rate=rate,
            error=error,
        )
        label = setting.label
    disturbances = tuple(
        dataclasses.replace(d, t=t, size=size)
        for d, (point, t, size) in zip(base.disturbances, evals.disturbances, strict=True)
        if d.point.value == point
    )
    if len(disturbances) != len(base.disturbances):
        raise ValueError("the evaluation set must name the base scenario's disturbance points")
    return [
        base.replace(
            name=f"{label}-{evals.name}-{seed}",
            seed=seed,
            controller=controller,
            disturbances=disturbances,
        )
        for seed in evals.seeds
    ]


def _metrics(run: fdi.Run) -> dict[str, float]:
    m = run.metrics
    out = {
        "rmse_m": float(m["rmse_m"]),
        "rmse_undisturbed_m": float(m["rmse_undisturbed_m"]),
        "peak_error_m": float(m["peak_error_m"]),
    }
    for i, d in enumerate(m.get("disturbances", [])):
        rec = d.get("recovery_s")  # not settled: the window's length after the end
        window = float(d["window_end_s"]) - float(d["end_s"])
        out[f"recovery_d{i + 1}_s"] = float(window if rec is None else rec)
    jit = gain_jitter(run)
    for g, name in enumerate(("kp", "ki", "kd")):
        for j in range(jit.shape[0]):
            out[f"jitter_{name}_j{j + 1}"] = float(jit[j, g])
    return out


def evaluate(runs: list[fdi.Scenario]) -> dict[str, np.ndarray]:
    """Per metric, its values over the runs' seeds."""
    done = fdi.simulate(runs)
    rows = [_metrics(r) for r in done]
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def main(argv: list[str] | None = None) -> int:
    """Run the sweep, the pick and the held-out comparison; print JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=3.0, help="run length, s (default 3)")
    ap.add_argument("--quick", action="store_true", help="four settings, two seeds per set")
    ap.add_argument("--out", type=Path, help="also write the JSON here")
    args = ap.parse_args(argv)
    start = time.perf_counter()
    pick_set, held_set = split(args.quick)
    grid = QUICK_GRID if args.quick else GRID
    base = fdi.Scenario.load("paper-feasible").replace(duration=args.duration)
    # 3 s runs: the calibration's tail fits need about 48 s of fault-free data (16 runs);
    # the shipped 4 give 12 s, too few excursions of the CUSUM on the identified model
    base = base.replace(
        diagnosis=dataclasses.replace(
            base.diagnosis, calibration_runs=max(4, math.ceil(48.0 / args.duration))
        )
    )
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        from fdi.sim.calibration_kalman import resolve_intensity
        from fdi.sim.fit import calibrate_scenario
        from fdi.sim.identification import identify_scenario
        from fdi.sim.prepare import RobotCache

        model = identify_scenario(base).save(folder / "model.toml")
        base = base.replace(diagnosis=dataclasses.replace(base.diagnosis, model=str(model)))
        base = resolve_intensity(base, RobotCache())[0]
        print(
            f"model {base.diagnosis.model}, Kalman intensity "
            f"{base.diagnosis.kalman.disturbance_intensity} (N m)^2/s",
            file=sys.stderr,
        )
        cal = calibrate_scenario(base).save(folder / "calibration.toml")
        base = base.replace(diagnosis=dataclasses.replace(base.diagnosis, calibration=str(cal)))
        sweep: dict[str, dict[str, float]] = {}
        for s in settings(grid):
            values = evaluate(scenarios(base, s, pick_set, folder))
            sweep[s.label] = {k: float(np.mean(v)) for k, v in values.items()}
            print(f"{s.label}: {1e3 * sweep[s.label]['rmse_m']:.4f} mm", file=sys.stderr)
        fixed_pick = evaluate(scenarios(base, None, pick_set, folder))
        best_label = pick_best({k: v["rmse_m"] for k, v in sweep.items()})
        best = next(s for s in settings(grid) if s.label == best_label)
        fuzzy_held = evaluate(scenarios(base, best, held_set, folder))
        shipped = Setting(0.15, 0.15, 0.05, 0.5, "observer")
        shipped_held = evaluate(scenarios(base, shipped, held_set, folder))
        fixed_held = evaluate(scenarios(base, None, held_set, folder))
    held: dict[str, Any] = {}
    for key in fixed_held:
        held[key] = {
            "fuzzy": interval95(fuzzy_held[key]),
            "fixed": interval95(fixed_held[key]),
            "fuzzy_minus_fixed": interval95(fuzzy_held[key] - fixed_held[key]),
            "shipped_minus_fixed": interval95(shipped_held[key] - fixed_held[key]),
        }
    diff = held["rmse_m"]["fuzzy_minus_fixed"]
    report = {
        "benchmark": "fuzzy_tuning",
        "scenario": "paper-feasible",
        "arm": "ideal" if base.plant.mismatch.ideal else "true",
        "model": Path(str(base.diagnosis.model)).name,
        "kalman_intensity": base.diagnosis.kalman.disturbance_intensity,
        "duration_s": args.duration,
        "pick_set": dataclasses.asdict(pick_set),
        "held_out_set": dataclasses.asdict(held_set),
        "grid": {k: list(v) for k, v in grid.items()},
        "pick_metric": "rmse_m (mean over the pick seeds)",
        "sweep": sweep,
        "fixed_pid_pick": {k: float(np.mean(v)) for k, v in fixed_pick.items()},
        "best": dataclasses.asdict(best) | {"label": best_label},
        "held_out": held,
        "fuzzy_wins_held_out_rmse": bool(diff["hi"] < 0.0),
        "python": platform.python_version(),
        "elapsed_s": round(time.perf_counter() - start, 1),
    }
    text = json.dumps(report, indent=1)
    if args.out is not None:
        args.out.write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
