"""The ``fdi fit`` command: a scenario's diagnosis fitted, printed and saved as one file.

``fdi fit SCENARIO [--out FILE]`` runs :func:`fdi.fit` (through the fit cache
unless ``--no-cache``), prints what was fitted (:func:`describe`: the observers'
model and its held-out error, the Kalman intensity, the motion normalisation's
coefficients when fitted, each detector's threshold, the provenance) and writes
the fit with :meth:`fdi.Fitted.save`; ``fdi run --fitted FILE`` then runs on it
(:func:`split_fitted`).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from fdi.errors import ConfigError

if TYPE_CHECKING:
    from fdi.scenario import Scenario
    from fdi.sim.fitted import Fitted

__all__ = ["COMMANDS", "add_commands", "describe", "dispatch", "split_fitted"]

COMMANDS = ("fit",)


def add_commands(sub: Any) -> None:
    """Add ``fit`` to the ``fdi`` parser's subcommands."""
    p = sub.add_parser(
        "fit",
        help="fit a scenario's diagnosis (model, Kalman intensity, thresholds) and save it",
        description=(
            "Fit a scenario's diagnosis on fault-free copies of it, as fdi.fit does: the "
            "observers' model (diagnosis.model = 'identified'), the Kalman intensity "
            "('calibrated'), the motion normalisation's coefficients (when left to the fit) "
            "and the detector thresholds. Prints what it fitted and writes one JSON file for "
            "`fdi run --fitted` and fdi.load_fitted."
        ),
    )
    p.add_argument("scenario", help="shipped scenario name (see `fdi scenarios`) or TOML path")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="fit file to write (.json; default: out/<scenario name>.fitted.json)",
    )
    p.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="run length, s (default: the scenario's; a fit serves runs of its length)",
    )
    p.add_argument("--json", action="store_true", help="print what was fitted as JSON")
    p.add_argument("--no-cache", action="store_true", help="refit even if the fit cache has it")


def dispatch(args: argparse.Namespace) -> int:
    """Run a parsed ``fit`` command; returns the exit code."""
    from fdi._output import check_file
    from fdi.scenario import Scenario
    from fdi.sim.fit import fit

    scenario = Scenario.load(args.scenario)
    if args.duration is not None:
        scenario = scenario.replace(duration=args.duration)
    out = args.out if args.out is not None else Path("out") / f"{scenario.name}.fitted.json"
    if out.suffix != ".json":
        raise ConfigError(
            f"the fit file must end in .json, got {out.name!r}", key="--out", source="command line"
        )
    check_file(out)  # before the work: a read-only folder, a folder in the way
    fitted = fit(scenario, cache=not args.no_cache)
    path = fitted.save(out)
    table = describe(fitted)
    if args.json:
        json.dump({**table, "file": str(path)}, sys.stdout, indent=2, default=str)
        sys.stdout.write("\n")
    else:
        print(format_description(table))
        print(f"fitted: {path}")
    return 0


def describe(fitted: Fitted) -> dict[str, Any]:
    """What a fit holds, as plain values: one entry per part, and the thresholds.

    Returns:
        ``fingerprint``, ``scenario``, ``seed``, ``package_version``, ``diagnosed``,
        and when diagnosed ``model``, ``intensity``, ``normalisation`` and
        ``calibration`` (each its provenance, with the values fitted) and
        ``thresholds`` (:func:`fdi.sim.calibration_report.report` of the set).
    """
    prov = dict(fitted.provenance)
    out: dict[str, Any] = {
        "fingerprint": fitted.fingerprint,
        "scenario": prov.get("scenario"),
        "seed": prov.get("seed"),
        "package_version": prov.get("package_version"),
        "diagnosed": fitted.diagnosed,
    }
    if not fitted.diagnosed:
        return out
    q_d = fitted.intensity
    out["model"] = dict(prov.get("model") or {"source": "nominal"})
    out["intensity"] = {
        **dict(prov.get("intensity") or {"source": "given"}),
        "value": list(q_d) if isinstance(q_d, tuple) else q_d,
    }
    norm = fitted.normalisation
    out["normalisation"] = (
        dict(prov.get("normalisation") or {})
        if norm is not None
        else {"source": "the scenario's [diagnosis.normalisation]"}
    )
    out["calibration"] = dict(prov.get("calibration") or {})
    if fitted.calibration is not None:
        from fdi.sim.calibration_report import report

        data = [c.data for c in fitted.calibration.detectors.values()]
        seconds = max((d.n_samples * d.dt for d in data), default=0.0)
        out["thresholds"] = report(fitted.calibration, {}, run_seconds=max(seconds, 1e-9))
    return out


def format_description(table: Mapping[str, Any]) -> str:
    """:func:`describe`'s table as text: a line or two per part, then the thresholds."""
    lines = [
        f"fit {table['fingerprint']} of scenario {table['scenario']!r} "
        f"(seed {table['seed']}, pin-fdi {table['package_version']})"
    ]
    if not table["diagnosed"]:
        lines.append("the scenario runs no diagnosis: nothing fitted")
        return "\n".join(lines)
    lines += _model_lines(table["model"])
    lines += _intensity_lines(table["intensity"])
    norm = table["normalisation"]
    if "velocity" in norm:
        lines.append(
            f"normalisation: motion, fitted on {_motions(norm)}; velocity "
            f"{_numbers(norm['velocity'])}, acceleration {_numbers(norm['acceleration'])}"
        )
    else:
        lines.append(f"normalisation: {norm['source']}")
    lines.append(f"calibration: {_calibration_text(table['calibration'])}")
    if "thresholds" in table:
        from fdi.sim.calibration_report import format_report

        lines.append(format_report(table["thresholds"]))
    return "\n".join(lines)


def _model_lines(m: Mapping[str, Any]) -> list[str]:
    source = m.get("source")
    if source == "identified":
        lines = [
            f"model: identified on {m['runs']} fault-free run(s) of {m['copy_s']:g} s "
            f"(seeds {_seeds(m['seeds'])})"
        ]
        urdf, ident = m.get("holdout_rms_nominal") or [], m.get("holdout_rms_identified") or []
        if urdf:
            lines.append(
                f"  held-out torque RMS per joint, N m: URDF {_numbers(urdf)}, "
                f"identified {_numbers(ident)} (runs {', '.join(map(str, m['holdout_runs']))})"
            )
        return lines
    if source == "file":
        return [f"model: the file {m['path']}"]
    return ["model: nominal (the robot's URDF)"]


def _intensity_lines(q: Mapping[str, Any]) -> list[str]:
    value = q["value"]
    shown = _numbers(value) if isinstance(value, list) else f"{value:.4g}"
    if q.get("source") != "calibrated":
        return [f"intensity: q_d = {shown} (N m)^2/s, as the scenario gives it"]
    names = {"gated_mean": "NIS gated mean", "target": "target", "median": "median"}
    extra = ", ".join(
        f"{label} {q[key]:.3g}"
        for key, label in names.items()
        if isinstance(q.get(key), int | float) and math.isfinite(q[key])
    )
    return [
        f"intensity: q_d = {shown} (N m)^2/s, calibrated on {len(q.get('seeds', []))} "
        f"fault-free cop(ies) of {q.get('copy_s', 0.0):g} s" + (f" ({extra})" if extra else "")
    ]


def _calibration_text(c: Mapping[str, Any]) -> str:
    if c.get("source") == "file":
        return f"the saved set {c['path']}"
    if c.get("calibration_motions") == "training":
        return f"fitted on {_motions(c)}"
    if c.get("source") == "fitted":
        return (
            f"fitted on {c.get('runs')} fault-free cop(ies) of {c.get('copy_s', 0.0):g} s "
            f"(seeds {_seeds(c.get('seeds', []))})"
        )
    return "none"


def _motions(p: Mapping[str, Any]) -> str:
    motions = p.get("motions") or {}
    names = ", ".join(f"{k} ({len(v.get('seeds', []))} runs)" for k, v in motions.items())
    return f"the training motions {names} of {p.get('copy_s', 0.0):g} s each"


def _numbers(xs: Sequence[float]) -> str:
    return "[" + ", ".join(f"{float(x):.4g}" for x in xs) + "]"


def _seeds(seeds: Sequence[int]) -> str:
    shown = ", ".join(str(s) for s in seeds[:3])
    return shown + (f", ... {len(seeds)} in all" if len(seeds) > 3 else "")


def split_fitted(
    scenarios: Sequence[Scenario], files: Sequence[Path]
) -> tuple[list[Fitted | None], list[Fitted]]:
    """Each scenario's fit among the fit files given (``None``: fitted as usual).

    A file serves the scenarios whose fingerprint it has (with
    ``diagnosis.calibration_check = false``, those of the same robot, control period
    and detectors: :meth:`fdi.Fitted.check`); the first file that serves a scenario
    is its fit.

    Returns:
        One fit or ``None`` per scenario, and the fits loaded.

    Raises:
        ConfigError: A file that reads as no fit, or one that serves none of the
            scenarios, naming its fingerprint and the first scenario's.
    """
    from fdi.sim.fitted import load_fitted

    loaded = [load_fitted(f) for f in files]
    out: list[Fitted | None] = [None] * len(scenarios)
    for fitted in loaded:
        served = False
        for i, s in enumerate(scenarios):
            try:
                fitted.check(s)
            except ConfigError:
                continue
            out[i] = fitted if out[i] is None else out[i]
            served = True
        if not served and scenarios:
            fitted.check(scenarios[0])  # raises, naming both fingerprints
    return out, loaded
