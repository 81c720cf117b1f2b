"""The derived scenario as a commented TOML file a user edits (``fdi scenario new``)."""

from __future__ import annotations

import textwrap

from fdi.derive import (
    CALIBRATION_MARGIN,
    EFFORT_FRACTION,
    EXPECTED_ERROR,
    INERTIA_MARGIN,
    LAG_PHASE,
    MIN_PID_SHARE,
    OMEGA_DT,
    POSITION_CLEARANCE,
    VELOCITY_FRACTION,
    Derivation,
)
from fdi.derive_mismatch import COULOMB_SHARE, FRICTION_STEP, VISCOUS_PER_EFFORT
from fdi.derive_sensing import (
    ENCODER_COUNTS,
    GAIN_ERROR,
    POSITION_NOISE,
    RIPPLE_SHARE,
    TORQUE_NOISE_SHARE,
    VELOCITY_NOISE,
)
from fdi.scenario import Scenario

__all__ = ["derived_toml"]


def _row(values: tuple[float, ...], fmt: str = ".4g") -> str:
    return ", ".join(format(v, fmt) for v in values)


def derived_toml(derivation: Derivation) -> str:
    """The scenario of ``derivation`` as TOML, headed by how each value was derived.

    ``Scenario.from_toml`` of the text equals ``Scenario.from_dict(derivation.table)``.
    """
    d = derivation
    s = Scenario.from_dict(d.table, source="derived scenario")
    friction = (
        "the Panda's identified link-side friction, F_v = fv and F_c = phi1 / 2 "
        "(Gaz et al., RA-L 2019, Table I)"
        if s.robot == "panda"
        else f"F_v = {VISCOUS_PER_EFFORT} s/rad x effort and F_c = {COULOMB_SHARE:.0%} of effort "
        "(UR10e: 0.046-0.069 s/rad and 3-5 %, Mamedov & Mikhel, Front. Robot. AI 2020)"
    )
    lines = [
        f"# Scenario derived from the URDF of {s.robot!r} by `fdi scenario new` "
        "(fdi.Scenario.for_robot, module fdi.derive). Edit freely: it loads with Scenario.load.",
        "#",
        f"# Joints (model order):       {', '.join(d.joint_names)}",
        f"# URDF lower limit, rad|m:    {_row(d.q_min)}",
        f"# URDF upper limit, rad|m:    {_row(d.q_max)}",
        f"# reference lowest:           {_row(d.q_low)}",
        f"# reference highest:          {_row(d.q_high)}",
        f"# URDF velocity limit:        {_row(d.v_max)}",
        f"# reference peak |qd|:        {_row(d.qd_peak)}",
        f"# URDF effort limit, N·m|N:   {_row(d.effort_max)}",
        f"# peak torque needed:         {_row(d.tau_need_peak)}",
        f"# max_q M_jj, kg·m²|kg:       {_row(d.inertia)}",
        f"# pole omega, rad/s:          {_row(d.omega)}",
        "#",
        "# Trajectory: an ellipse of the tool around a well-conditioned configuration, period "
        f"{d.period:.4g} s,",
        f"# checked on the planner's joint reference: every joint {POSITION_CLEARANCE:.0%} of its "
        f"range clear of both limits, |qd| <= {VELOCITY_FRACTION:.0%} of its limit, and",
        f"# (1 + {INERTIA_MARGIN}) |RNEA(q, qd, qdd)| + F_v |qd| + F_c <= "
        f"{EFFORT_FRACTION - MIN_PID_SHARE:.0%} of its effort limit.",
        f"# Self-collision: {d.collision}.",
        "# Gains: pole placement Kp = 3 m w², Ki = m w³, Kd = 3 m w on m = max_q M_jj, with",
        f"# w = min({OMEGA_DT} / dt, sqrt(f effort / (3 m k e))), e = {EXPECTED_ERROR} rad, "
        f"k = {d.gain_factor:g} (the rule base's largest Kp factor),",
        f"# f = {EFFORT_FRACTION} - peak torque needed / effort: the command stays within "
        f"{EFFORT_FRACTION:.0%} of the effort limit; and w <= {LAG_PHASE} m_eff / (3 m k L) "
        "keeps the lag L = (delay + 1) dt",
        f"# to {LAG_PHASE} rad at the crossover k Kd / m_eff, m_eff = 1 / (M^-1)_jj at its "
        "smallest on the reference.",
        f"# True arm ([plant.mismatch]): friction {friction},",
        f"# each capped at F dt / m_eff <= {FRICTION_STEP} (Coulomb: its slope at rest F_c / "
        "v_s), m_eff at its smallest over the workspace;",
        "# masses 5 % (URDF ±10 % as 2σ, Mamedov & Mikhel), centres of mass 5 mm and inertias "
        "10 % (Gaz et al.);",
        "# actuator delay 4 ms on UR arms (UR client library issue #86), else 1 ms (Franka docs).",
        f"# Sensors ([sensors]): the shipped bases' {ENCODER_COUNTS}-count encoder, position "
        f"noise {POSITION_NOISE:g} rad, velocity noise {VELOCITY_NOISE:g} rad/s;",
        f"# torque read as motor current x torque constant: noise {TORQUE_NOISE_SHARE:.1%} and "
        f"ripple {RIPPLE_SHARE:.1%} of effort, torque-constant error {GAIN_ERROR:.0%}",
        "# (UR CB3 ±5 N·m, Panda 0.16-1.0 N·m RMS after identification, Gaz et al.; ripple and "
        "constant error assumed: docs/sensing.md).",
        "# Diagnosis: the spec's defaults, on an identified model, with the thresholds "
        f"calibrated for 1/{CALIBRATION_MARGIN:g} of the false-alarm target (calibration_margin, "
        "a margin for their tail fit's extrapolation, fdi.derive.CALIBRATION_MARGIN), with the "
        "friction adaptation "
        "and the re-basing on ([diagnosis.adaptation], [diagnosis.rebase]; docs/robustness.md); "
        "the motion normalisation is off: its coefficients are fitted per arm and model; the "
        "identification's excitations slow a joint's PID where they would cost its lag margin "
        "([diagnosis.identification] lag_check; fdi.control.lag).",
    ]
    return "\n".join([*(_wrapped(line) for line in lines), "", s.to_toml()])


def _wrapped(line: str, width: int = 100) -> str:
    """A comment line broken at ``width`` characters, continued with ``#   ``."""
    if len(line) <= width:
        return line
    return "\n".join(
        textwrap.wrap(
            line,
            width=width,
            subsequent_indent="#   ",
            break_on_hyphens=False,
            break_long_words=False,
        )
    )
