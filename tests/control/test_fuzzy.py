"""Fuzzy rule bases, Mamdani inference and the fuzzy self-tuning PID."""

from __future__ import annotations

import dataclasses
import functools
import textwrap
from pathlib import Path

import numpy as np
import pytest
import skfuzzy as fuzz
from hypothesis import given, settings
from hypothesis import strategies as st
from skfuzzy import control as skctrl

from fdi.control import (
    DerivativeMode,
    FuzzyPID,
    InferenceMethod,
    MamdaniInference,
    MembershipFunction,
    MFKind,
    PIDConfig,
    PIDGains,
    RuleBase,
    control_surface,
    load_rule_base,
    rule_base_names,
    trapmf,
    trimf,
)
from fdi.control._centroid import CentroidKernel
from fdi.errors import ConfigError
from fdi.robot import Robot

SHIPPED = ("liu7x7", "seed7x9")

# Liu Jinkun's tables as printed: rows e = NB..PB, columns ec = NB..PB.
LIU = {
    "kp": "PB PB PM PM PS ZO ZO / PB PB PM PS PS ZO NS / PM PM PM PS ZO NS NS / "
    "PM PM PS ZO NS NM NM / PS PS ZO NS NS NM NM / PS ZO NS NM NM NM NB / ZO ZO NM NM NM NB NB",
    "ki": "NB NB NM NM NS ZO ZO / NB NB NM NS NS ZO ZO / NB NM NS NS ZO PS PS / "
    "NM NM NS ZO PS PM PM / NM NS ZO PS PS PM PB / ZO ZO PS PS PM PB PB / ZO ZO PS PM PM PB PB",
    "kd": "PS NS NB NB NB NM PS / PS NS NB NM NM NS ZO / ZO NS NM NM NS NS ZO / "
    "ZO NS NS NS NS NS ZO / ZO ZO ZO ZO ZO ZO ZO / PB PS PS PS PS PS PB / PB PM PM PM PS PS PB",
}


_ROBOT = Robot.load("arm2dof")  # for the hypothesis test, which cannot take fixtures


# --- membership functions -------------------------------------------------------------


def test_membership_values_closed_form() -> None:
    x = np.array([-1.0, 0.0, 0.25, 1.0, 1.5, 2.0, 3.0])
    # trimf(0, 1, 2): 0 at the feet, 1 at the peak, linear between.
    np.testing.assert_array_equal(trimf(x, 0.0, 1.0, 2.0), [0, 0, 0.25, 1, 0.5, 0, 0])
    # trapmf(0, 1, 2, 3): plateau [1, 2].
    np.testing.assert_array_equal(trapmf(x, 0.0, 1.0, 2.0, 3.0), [0, 0, 0.25, 1, 1, 1, 0])
    # Vertical left edge a == b: 1 at and right of the edge, 0 left of it.
    np.testing.assert_array_equal(trimf(x, 0.0, 0.0, 1.0), [0, 1, 0.75, 0, 0, 0, 0])
    np.testing.assert_array_equal(trapmf(x, -1.0, -1.0, 0.0, 2.0), [1, 1, 0.875, 0.5, 0.25, 0, 0])


@pytest.mark.parametrize(
    "kind, points",
    [
        (MFKind.TRIMF, (-3.0, -3.0, -2.0)),
        (MFKind.TRIMF, (-1.0, 0.0, 1.0)),
        (MFKind.TRIMF, (2.25, 3.0, 3.0)),
        (MFKind.TRAPMF, (-2.0, -1.0, 0.5, 2.0)),
        (MFKind.TRAPMF, (-3.0, -3.0, -1.0, 0.0)),
    ],
)
def test_membership_matches_skfuzzy(kind: MFKind, points: tuple[float, ...]) -> None:
    x = np.round(np.linspace(-3, 3, 601), 10)  # contains every break point
    ref = fuzz.trimf(x, list(points)) if kind is MFKind.TRIMF else fuzz.trapmf(x, list(points))
    np.testing.assert_allclose(MembershipFunction(kind, points)(x), ref, atol=1e-12)


def test_membership_function_validation() -> None:
    with pytest.raises(ConfigError, match=r"points: trimf needs 3 points, got 4"):
        MembershipFunction(MFKind.TRIMF, (0.0, 1.0, 2.0, 3.0))
    with pytest.raises(ConfigError, match=r"points: points must be non-decreasing"):
        MembershipFunction(MFKind.TRAPMF, (0.0, 2.0, 1.0, 3.0))


# --- rule bases ---------------------------------------------------------------------------


def test_shipped_rule_bases() -> None:
    assert set(SHIPPED) <= set(rule_base_names())
    liu = load_rule_base("liu7x7")
    assert (
        liu.e.labels
        == liu.ec.labels
        == liu.output.labels
        == ("NB", "NM", "NS", "ZO", "PS", "PM", "PB")
    )
    for g, table in LIU.items():
        assert getattr(liu, g).rows == tuple(tuple(r.split()) for r in table.split(" / "))
    seed = load_rule_base("seed7x9")
    assert seed.e.labels == ("NB", "NM", "NS", "AZ", "PS", "PM", "PB")
    assert (
        seed.ec.labels
        == seed.output.labels
        == ("NB", "NM", "NS", "NZ", "AZ", "PZ", "PS", "PM", "PB")
    )
    assert seed.table_indices().shape == (3, 7, 9)
    assert liu.e.scale == pytest.approx(3 / 0.05)


def _resample_liu(table: str) -> tuple[tuple[str, ...], ...]:
    """The construction rule stated in control/seed7x9.toml."""
    l7 = "NB NM NS ZO PS PM PB".split()
    l9 = "NB NM NS NZ AZ PZ PS PM PB".split()
    rows = []
    for row in table.split(" / "):
        v = np.interp(
            -3 + 0.75 * np.arange(9), np.arange(-3, 4), [l7.index(x) - 3 for x in row.split()]
        )
        k = (v + 3) / 0.75
        tie = np.isclose(k - np.floor(k), 0.5)
        k = np.where(tie, np.where(k > 4, np.floor(k), np.ceil(k)), np.round(k)).astype(int)
        rows.append(tuple(l9[i] for i in k))
    return tuple(rows)


def test_seed7x9_tables_follow_their_stated_rule() -> None:
    seed = load_rule_base("seed7x9")
    for g, table in LIU.items():
        assert getattr(seed, g).rows == _resample_liu(table)


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "rb.toml"
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture()
def liu_source() -> str:
    from fdi._data import data_dir

    return (data_dir("control") / "liu7x7.toml").read_text()


def test_rule_base_unknown_name_lists_shipped() -> None:
    with pytest.raises(
        ConfigError, match=r"unknown rule base 'nope'; shipped rule bases: .*liu7x7.*seed7x9"
    ):
        load_rule_base("nope")


@pytest.mark.parametrize(
    "edit, message",
    [
        (
            ("[kp]\nscale = 0.15", "[kp]\nscale = 0.15\nsacle = 1.0"),
            r"kp\.sacle: unknown key 'sacle'; valid keys: max, min, scale, table",
        ),
        (
            ("\nrange = 0.05\n", "\nrange = '0.05'\n"),
            r"e\.range: expected a number, got str '0.05'",
        ),
        (
            ('"PB PB PM PM PS ZO ZO",', '"PB PB PM PM PS ZO XX",'),
            r"kp\.table\[0\]: unknown output label 'XX'; valid: NB, NM, NS, ZO, PS, PM, PB",
        ),
        (
            ('"PB PB PM PM PS ZO ZO",', '"PB PB PM PM PS ZO",'),
            r"kp\.table\[0\]: needs 7 labels \(one per ec set NB NM NS ZO PS PM PB\), got 6",
        ),
        (
            ('  "ZO ZO NM NM NM NB NB",\n]', "]"),
            r"kp\.table: needs 7 rows \(one per e set NB NM NS ZO PS PM PB\), got 6",
        ),
        (
            ("[e]\nuniverse = [-3.0, 3.0]", "[e]\nuniverse = [-3.0, 4.0]"),
            r"e\.universe: an input universe must be symmetric, got \[-3.0, 4.0\]",
        ),
        (
            (
                "[output]\nuniverse = [-3.0, 3.0]\nsets = [\n"
                '  { name = "NB", mf = "trimf", points = [-3.0, -3.0, -2.0] },\n'
                '  { name = "NM", mf = "trimf", points = [-3.0, -2.0, -1.0] },',
                "[output]\nuniverse = [-3.0, 3.0]\nsets = [\n"
                '  { name = "NB", mf = "trimf", points = [-3.0, -3.0, -2.0] },\n'
                '  { name = "NM", mf = "trimf", points = [-2.0, -2.0, -1.0] },',
            ),
            r"output\.sets\[1\]\.points: output set 'NM' has a vertical edge inside the universe",
        ),
        (
            (
                'mf = "trimf", points = [-3.0, -3.0, -2.0] },',
                'mf = "gaussmf", points = [-3.0, -3.0, -2.0] },',
            ),
            r"e\.sets\[0\]\.mf: unknown value 'gaussmf'; valid: 'trimf', 'trapmf'",
        ),
        (("min = 0.5", "min = 1.2"), r"kp\.min: must be in \[0, 1\] \(relative to K0\), got 1.2"),
    ],
)
def test_rule_base_load_errors(
    tmp_path: Path, liu_source: str, edit: tuple[str, str], message: str
) -> None:
    old, new = edit
    assert old in liu_source
    path = _write(tmp_path, liu_source.replace(old, new, 1))
    with pytest.raises(ConfigError, match=message) as info:
        load_rule_base(path)
    assert str(path) in str(info.value)


def test_rule_base_file_name_is_default_name(tmp_path: Path, liu_source: str) -> None:
    path = tmp_path / "mine.toml"
    path.write_text(liu_source.replace('name = "liu7x7"\n', ""))
    assert load_rule_base(path).name == "mine"


# --- inference against scikit-fuzzy ------------------------------------------------------


def _sk_mfs(var, u: np.ndarray) -> list[np.ndarray]:
    out = []
    for s in var.sets:
        p = list(s.points)
        out.append(fuzz.trimf(u, p) if s.mf is MFKind.TRIMF else fuzz.trapmf(u, p))
    return out


def _skfuzzy_lowlevel(rb: RuleBase, e: np.ndarray, ec: np.ndarray) -> np.ndarray:
    """The same Mamdani system from scikit-fuzzy's functions: min AND, min implication,
    max aggregation, centroid; universes sampled every 0.005 (all break points on it)."""
    u_in = np.round(np.linspace(*rb.e.universe, 1201), 10)
    u_ec = np.round(np.linspace(*rb.ec.universe, 1201), 10)
    u_out = np.round(np.linspace(*rb.output.universe, 1201), 10)
    mf_e, mf_ec, mf_out = _sk_mfs(rb.e, u_in), _sk_mfs(rb.ec, u_ec), _sk_mfs(rb.output, u_out)
    tables = rb.table_indices()
    out = np.empty((len(e), 3))
    for n, (x, y) in enumerate(zip(e, ec, strict=True)):
        mu = [fuzz.interp_membership(u_in, m, x) for m in mf_e]
        nu = [fuzz.interp_membership(u_ec, m, y) for m in mf_ec]
        for g in range(3):
            agg = np.zeros_like(u_out)
            for i, mi in enumerate(mu):
                for j, nj in enumerate(nu):
                    w = np.fmin(mi, nj)
                    if w > 0:
                        agg = np.fmax(agg, np.fmin(w, mf_out[tables[g, i, j]]))
            out[n, g] = fuzz.defuzz(u_out, agg, "centroid")
    return out


@functools.cache
def _oracle_grid(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    g = np.linspace(-3, 3, 15)
    ee, cc = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    return ee, cc, _skfuzzy_lowlevel(load_rule_base(name), ee, cc)


@pytest.mark.parametrize("name", SHIPPED)
@pytest.mark.parametrize("method", list(InferenceMethod))
def test_inference_matches_skfuzzy_lowlevel(name: str, method: InferenceMethod) -> None:
    rb = load_rule_base(name)
    ee, cc, ref = _oracle_grid(name)
    got = MamdaniInference(rb, method=method)(ee, cc)
    width = rb.output.universe[1] - rb.output.universe[0]
    assert np.abs(got - ref).max() < 1e-3 * width
    if method is InferenceMethod.EXACT:  # the exact path is much closer than the tolerance
        assert np.abs(got - ref).max() < 1e-5 * width


@pytest.mark.slow  # scikit-fuzzy builds its 147-rule graph in 15-30 s
@pytest.mark.parametrize("name", SHIPPED)
def test_inference_matches_skfuzzy_control(name: str) -> None:
    rb = load_rule_base(name)
    u = np.round(np.linspace(-3, 3, 601), 10)
    e, ec = skctrl.Antecedent(u, "e"), skctrl.Antecedent(u, "ec")
    outs = {gn: skctrl.Consequent(u, gn, defuzzify_method="centroid") for gn in ("kp", "ki", "kd")}
    for var, fv in ((e, rb.e), (ec, rb.ec)):
        for s, m in zip(fv.sets, _sk_mfs(fv, u), strict=True):
            var[s.name] = m
    for o in outs.values():
        for s, m in zip(rb.output.sets, _sk_mfs(rb.output, u), strict=True):
            o[s.name] = m
    rules = [
        skctrl.Rule(e[se] & ec[sc], outs[gn][getattr(rb, gn).rows[i][j]])
        for gn in outs
        for i, se in enumerate(rb.e.labels)
        for j, sc in enumerate(rb.ec.labels)
    ]
    sim = skctrl.ControlSystemSimulation(skctrl.ControlSystem(rules))
    exact = MamdaniInference(rb, method=InferenceMethod.EXACT)
    for x, y in [(0.37, -1.21), (-2.6, 2.95), (1.5, 0.0), (-0.2, -2.3)]:
        sim.input["e"], sim.input["ec"] = x, y
        sim.compute()
        ref = [sim.output[gn] for gn in ("kp", "ki", "kd")]
        np.testing.assert_allclose(exact(x, y), ref, atol=1e-4)


@pytest.mark.parametrize("name, bound", [("liu7x7", 1.5e-4), ("seed7x9", 2.3e-4)])
def test_surface_error_against_exact(name: str, bound: float) -> None:
    rb = load_rule_base(name)
    surface = control_surface(rb)
    exact = MamdaniInference(rb, method=InferenceMethod.EXACT)
    rng = np.random.default_rng(1)
    e, ec = rng.uniform(-3, 3, 20000), rng.uniform(-3, 3, 20000)
    # Plus a grid offset by a quarter step from the nodes, every third point.
    ne, nc = surface.shape
    ge = np.linspace(-3, 3, 4 * (ne - 1) + 1)[1::2][::3]
    gc = np.linspace(-3, 3, 4 * (nc - 1) + 1)[1::2][::3]
    e2, ec2 = (a.ravel() for a in np.meshgrid(ge, gc, indexing="ij"))
    e, ec = np.r_[e, e2], np.r_[ec, ec2]
    err = np.abs(surface(e, ec) - exact(e, ec)).max() / 6.0
    assert err < bound
    assert err > bound / 3  # the bound stated in the docs is the measured one


def test_surface_at_nodes_and_clipping() -> None:
    rb = load_rule_base("liu7x7")
    surface, exact = control_surface(rb), MamdaniInference(rb, method=InferenceMethod.EXACT)
    nodes = np.linspace(-3, 3, 193)[::7]
    ee, cc = (a.ravel() for a in np.meshgrid(nodes, nodes, indexing="ij"))
    np.testing.assert_allclose(surface(ee, cc), exact(ee, cc), atol=5e-6)
    # Inputs beyond the universe are clipped to it.
    np.testing.assert_allclose(
        surface([10.0, -7.0], [0.5, -99.0]), surface([3.0, -3.0], [0.5, -3.0])
    )
    np.testing.assert_allclose(exact([10.0], [0.5]), exact([3.0], [0.5]))


@pytest.mark.parametrize("name", SHIPPED)
def test_surface_point_is_the_lookup_bit_for_bit(name: str) -> None:
    # point() (Python floats, the small-batch loop) repeats lookup() (numpy) operation by
    # operation: random points, every node and half-way tie, beyond the universe, NaN.
    surface = control_surface(load_rule_base(name))
    ne, nc = surface.shape
    rng = np.random.default_rng(7)
    ties = np.arange(0.0, (min(ne, nc) - 1) / 2, 0.5)  # nodes and half-way points
    hx = np.r_[rng.uniform(-3, ne / 2 + 3, 3000), ties, -0.0]
    hy = np.r_[rng.uniform(-3, nc / 2 + 3, 3000), ties[::-1], 0.0]
    hx[:5], hy[5:10] = np.nan, np.nan
    h = np.stack([hx, hy])
    with np.errstate(invalid="ignore"):
        ref = surface.lookup(h.copy()).T
    got = np.array([surface.point(x, y) for x, y in zip(hx.tolist(), hy.tolist(), strict=True)])
    assert got.tobytes() == ref.tobytes()
    assert np.isnan(got[:10]).all() and not np.isnan(got[10:]).any()


def test_centroid_kernel_paths_and_quadrature() -> None:
    rb = load_rule_base("seed7x9")
    k = CentroidKernel(rb.output.functions, rb.output.universe)
    assert k.lines_per_cell == 2
    rng = np.random.default_rng(3)
    alpha = rng.uniform(0, 1, (50, k.n_sets)) * (rng.uniform(size=(50, k.n_sets)) < 0.5)
    alpha[:, 4] += 0.01
    a2, m2 = k._two_lines(alpha)
    a3, m3 = k._sorted(alpha)
    np.testing.assert_allclose(a2, a3, atol=1e-12)
    np.testing.assert_allclose(m2, m3, atol=1e-12)
    # Against a fine trapezoid rule on the sampled aggregate.
    y = np.linspace(-3, 3, 60001)
    mfs = np.array([f(y) for f in rb.output.functions])
    agg = np.minimum(alpha[:, :, None], mfs[None]).max(axis=1)
    np.testing.assert_allclose(a2, np.trapezoid(agg, y, axis=1), atol=1e-8)
    np.testing.assert_allclose(k(alpha), np.trapezoid(agg * y, y, axis=1) / a2, atol=1e-7)
    assert k(np.zeros((1, k.n_sets)))[0] == 0.0


def test_wide_overlapping_output_sets_use_the_general_kernel(
    liu_source: str, tmp_path: Path
) -> None:
    # Output triangles with feet two peaks away: three sets overlap in places.
    wide = [(-3, -3, -1), (-3, -2, 0), (-3, -1, 1), (-2, 0, 2), (-1, 1, 3), (0, 2, 3), (1, 3, 3)]
    labels = "NB NM NS ZO PS PM PB".split()
    sets = ",\n".join(
        f'  {{ name = "{n}", mf = "trimf", points = [{a:.1f}, {b:.1f}, {c:.1f}] }}'
        for n, (a, b, c) in zip(labels, wide, strict=True)
    )
    head, rest = liu_source.split("[output]")
    text = (
        head
        + f"[output]\nuniverse = [-3.0, 3.0]\nsets = [\n{sets},\n]\n\n[kp]"
        + rest.split("[kp]")[1]
    )
    rb = load_rule_base(_write(tmp_path, text))
    k = CentroidKernel(rb.output.functions, rb.output.universe)
    assert k.lines_per_cell > 2
    pts = np.array([[0.37, -1.21], [-2.6, 2.95], [1.5, 0.0], [2.2, -2.7]])
    ref = _skfuzzy_lowlevel(rb, pts[:, 0], pts[:, 1])
    got = MamdaniInference(rb, method=InferenceMethod.EXACT)(pts[:, 0], pts[:, 1])
    np.testing.assert_allclose(got, ref, atol=1e-5)


# --- fuzzy self-tuning PID ------------------------------------------------------------


def test_fuzzy_pid_gains_follow_the_rules(arm2dof: Robot) -> None:
    rb = load_rule_base("liu7x7")
    base = PIDGains.from_values([1000.0, 200.0], [5000.0, 900.0], [60.0, 8.0])
    opts = PIDConfig(gravity_compensation=False)
    exact = FuzzyPID(
        robot=arm2dof, gains=base, dt=1e-3, rule_base=rb, method=InferenceMethod.EXACT, config=opts
    )
    fast = FuzzyPID(robot=arm2dof, gains=base, dt=1e-3, rule_base=rb, config=opts, e_range=0.1)
    rng = np.random.default_rng(0)
    q_ref, v_ref = rng.uniform(-1, 1, (6, 2)), rng.uniform(-1, 1, (6, 2))
    q, v = q_ref - rng.uniform(-0.06, 0.06, (6, 2)), v_ref - rng.uniform(-0.6, 0.6, (6, 2))
    for c in (exact, fast):
        c.reset(6)
        c.step(q_ref, v_ref, np.zeros((6, 2)), q, v)
    # K = K0 (1 + s F(E, EC)), E = 3 e / e_range, EC = 3 ec / ec_range, s = 0.15
    f = MamdaniInference(rb, method=InferenceMethod.EXACT)
    for c, e_range in ((exact, 0.05), (fast, 0.1)):
        out = f(3 * (q_ref - q) / e_range, 3 * (v_ref - v) / 0.5)
        expect = base.as_array()[None] * (1 + 0.15 * out)
        tol = 1e-9 if c is exact else 2.5e-4 * 6 * 0.15 * base.as_array().max()
        np.testing.assert_allclose(c.gains, expect, atol=tol)


def test_fuzzy_pid_at_zero_error(arm2dof: Robot) -> None:
    base = PIDGains.from_values([1000.0, 200.0], [5000.0, 900.0], [60.0, 8.0])
    c = FuzzyPID(robot=arm2dof, gains=base, dt=1e-3, rule_base=load_rule_base("liu7x7"))
    q = np.zeros((1, 2))
    c.step(q, q, q, q, q)
    # Only rule (ZO, ZO) fires, fully: ZO for Kp and Ki (centroid 0), NS for Kd (centroid -1
    # of the triangle [-2, -1, 0]): Kd = Kd0 (1 + 0.15 * -1).
    np.testing.assert_allclose(c.gains[0], base.as_array() * [1.0, 1.0, 0.85], rtol=1e-6)


def test_fuzzy_pid_schedules_on_the_error_rate_in_both_derivative_modes(arm2dof: Robot) -> None:
    base = PIDGains.from_values([1000.0, 200.0], [5000.0, 900.0], [60.0, 8.0])
    rb = load_rule_base("liu7x7")
    q_ref, v_ref, a, q, v = (
        np.array([[0.02, -0.01]]),
        np.array([[0.3, 0.1]]),
        np.zeros((1, 2)),
        np.zeros((1, 2)),
        np.array([[0.1, 0.4]]),
    )
    taus, gains = [], []
    for mode in (DerivativeMode.ERROR_RATE, DerivativeMode.MEASUREMENT):
        c = FuzzyPID(
            robot=arm2dof,
            gains=base,
            dt=1e-3,
            rule_base=rb,
            config=PIDConfig(gravity_compensation=False, derivative=mode),
        )
        taus.append(c.step(q_ref, v_ref, a, q, v))
        gains.append(np.array(c.gains))
    np.testing.assert_array_equal(gains[0], gains[1])
    kd = gains[0][0, :, 2]
    # The two laws differ by Kd v_ref exactly.
    np.testing.assert_allclose(taus[0] - taus[1], kd * v_ref, rtol=1e-10)


@settings(max_examples=40, deadline=None)
@given(
    e=st.lists(st.floats(-10, 10), min_size=4, max_size=4),
    ec=st.lists(st.floats(-100, 100), min_size=4, max_size=4),
    k0=st.lists(st.floats(1e-3, 1e4), min_size=6, max_size=6),
    scale=st.sampled_from([0.15, 0.6]),
    name=st.sampled_from(SHIPPED),
)
def test_fuzzy_pid_gains_stay_within_bounds(e, ec, k0, scale, name) -> None:
    robot = _ROBOT
    rb = load_rule_base(name)
    if scale != 0.15:  # large increments: the clamp must act
        rb = dataclasses.replace(
            rb,
            kp=dataclasses.replace(rb.kp, scale=scale),
            kd=dataclasses.replace(rb.kd, scale=scale),
        )
    base = PIDGains.from_values(k0[0:2], k0[2:4], k0[4:6])
    c = FuzzyPID(
        robot=robot,
        gains=base,
        dt=1e-3,
        rule_base=rb,
        config=PIDConfig(gravity_compensation=False),
    )
    c.reset(2)
    q = np.zeros((2, 2))
    c.step(np.reshape(e, (2, 2)), np.reshape(ec, (2, 2)), q, q, q)
    lo, hi = c.gain_bounds
    g = c.gains
    assert np.all(g >= lo[None] * (1 - 1e-12)) and np.all(g <= hi[None] * (1 + 1e-12))
    assert np.all(np.isfinite(g))
