"""The fit report of an identified model as text and as JSON-compatible values."""

from __future__ import annotations

from typing import Any

from fdi.identify.model import IdentifiedModel

__all__ = ["format_report", "report_dict"]


def report_dict(model: IdentifiedModel) -> dict[str, Any]:
    """Per joint residual RMS before and after, friction, and the fit's figures."""
    rep = model.report
    return {
        "robot": model.robot,
        "joints": [
            {
                "joint": name,
                "rms_before": rep.rms_before[j],
                "rms_after": rep.rms_after[j],
                "viscous": model.viscous[j],
                "coulomb": model.coulomb[j],
                "stribeck": model.stribeck[j],
                "offset": model.offset[j],
            }
            for j, name in enumerate(model.joint_names)
        ],
        "rank": rep.rank,
        "n_params": rep.n_params,
        "condition_number": rep.condition_number,
        "samples": rep.samples,
        "runs": list(rep.runs),
        "torque_sources": list(rep.torque_sources),
        "cutoff_hz": rep.cutoff_hz,
        "v_s": model.v_s,
        "stribeck_velocity": model.stribeck_velocity,
        "friction_at_bound": list(rep.friction_at_bound),
        "trajectory": rep.trajectory,
        "holdout": {
            "runs": list(rep.holdout_runs),
            "rms_nominal": list(rep.holdout_rms_nominal),
            "rms_identified": list(rep.holdout_rms_identified),
            "rms_coulomb": list(rep.holdout_rms_coulomb),
        },
    }


def format_report(model: IdentifiedModel) -> str:
    """A table of residual RMS and friction per joint, then rank and condition number."""
    rep = model.report
    width = max(len("joint"), *(len(n) for n in model.joint_names))
    lines = [
        f"{'joint':<{width}}  {'RMS nominal':>12}  {'RMS fitted':>11}  "
        f"{'viscous':>10}  {'Coulomb':>9}  {'Stribeck':>9}  {'offset':>9}",
        f"{'':<{width}}  {'N·m':>12}  {'N·m':>11}  {'N·m·s/rad':>10}  {'N·m':>9}  "
        f"{'N·m':>9}  {'N·m':>9}",
    ]
    for j, name in enumerate(model.joint_names):
        lines.append(
            f"{name:<{width}}  {rep.rms_before[j]:>12.4g}  {rep.rms_after[j]:>11.4g}  "
            f"{model.viscous[j]:>10.4g}  {model.coulomb[j]:>9.4g}  "
            f"{model.stribeck[j]:>9.4g}  {model.offset[j]:>9.4g}"
        )
    sources = ", ".join(sorted(set(rep.torque_sources)))
    lines += [
        f"base parameters: rank {rep.rank} of {rep.n_params}, condition number "
        f"{rep.condition_number:.4g}",
        f"samples: {rep.samples} from {len(rep.runs)} run(s), torque {sources}, "
        f"filter {rep.cutoff_hz:g} Hz, v_s {model.v_s:g} rad/s"
        + (f", v_st {model.stribeck_velocity:g} rad/s" if model.has_stribeck else ""),
    ]
    if rep.trajectory:
        lines.append(f"fitted on: {rep.trajectory}")
    if rep.friction_at_bound:
        lines.append(
            "held at 0 (the data would make them negative): " + ", ".join(rep.friction_at_bound)
        )
    if rep.holdout_runs:
        lines += [
            f"held-out torque-prediction RMS on {len(rep.holdout_runs)} run(s) not fitted on "
            f"({', '.join(rep.holdout_runs)}):",
            f"{'joint':<{width}}  {'URDF':>12}  {'identified':>11}"
            + (f"  {'no Stribeck':>11}" if rep.holdout_rms_coulomb else ""),
            f"{'':<{width}}  {'N·m':>12}  {'N·m':>11}"
            + (f"  {'N·m':>11}" if rep.holdout_rms_coulomb else ""),
        ]
        for j, name in enumerate(model.joint_names):
            lines.append(
                f"{name:<{width}}  {rep.holdout_rms_nominal[j]:>12.4g}  "
                f"{rep.holdout_rms_identified[j]:>11.4g}"
                + (f"  {rep.holdout_rms_coulomb[j]:>11.4g}" if rep.holdout_rms_coulomb else "")
            )
    else:
        lines.append("held-out check: none (no held-out runs given)")
    return "\n".join(lines)
