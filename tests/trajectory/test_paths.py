from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad
from scipy.special import ellipe

from fdi.errors import ConfigError
from fdi.trajectory import ArcLengthTable, Circle, Ellipse, Line, Polyline


def ellipse_perimeter(a: float, b: float) -> float:
    # 4 a_max E(m), m = 1 - a_min^2 / a_max^2 (scipy's parameter m = k^2)
    hi, lo = max(a, b), min(a, b)
    return 4 * hi * ellipe(1 - lo**2 / hi**2)


def test_seed_ellipse_perimeter() -> None:
    e = Ellipse((0, 0, 0), 0.3, 0.7)
    assert e.length == pytest.approx(3.268567, abs=1e-6)
    assert e.length == pytest.approx(ellipse_perimeter(0.3, 0.7), abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(st.floats(0.01, 2.0), st.floats(0.01, 2.0), st.floats(-math.pi, math.pi))
def test_ellipse_perimeter_against_closed_form(a: float, b: float, phase: float) -> None:
    e = Ellipse((0.1, -0.2, 0.3), a, b, phase=phase)
    assert e.length == pytest.approx(ellipse_perimeter(a, b), rel=1e-12)


def test_arc_length_inverse_round_trip_and_quadrature_oracle() -> None:
    e = Ellipse((0, 0, 0), 0.3, 0.7, phase=0.4)
    theta = np.linspace(e.phase, e.phase + 2 * np.pi, 41)[:-1]
    s = e.arc_length(theta)
    np.testing.assert_allclose(e.angle(s), theta, atol=1e-12)

    # oracle: adaptive quadrature of |p'(theta)|
    def speed(v: float) -> float:
        return math.hypot(0.3 * math.sin(v), 0.7 * math.cos(v))

    for th, sk in zip(theta[::7], s[::7], strict=True):
        assert sk == pytest.approx(quad(speed, e.phase, th, epsabs=1e-13)[0], abs=1e-11)


def test_ellipse_arc_length_param_has_unit_speed_and_matches_numeric_derivatives() -> None:
    e = Ellipse((0.2, 0.0, 0.1), 0.3, 0.7, u=(0, 1, 0), w=(0, 0, 1), phase=1.0)
    s = np.linspace(0.05, e.length - 0.05, 50)
    p, tangent, curv = e.evaluate(s)
    np.testing.assert_allclose(np.linalg.norm(tangent, axis=1), 1.0, atol=1e-12)
    h = 1e-5
    num_t = (e.point(s + h) - e.point(s - h)) / (2 * h)
    h = 1e-4
    num_k = (e.point(s + h) - 2 * p + e.point(s - h)) / h**2
    np.testing.assert_allclose(tangent, num_t, atol=1e-8)
    np.testing.assert_allclose(curv, num_k, atol=1e-5)
    # curvature of an ellipse at the end of the a axis: a / b^2 (here u is world y)
    k0 = np.linalg.norm(Ellipse((0, 0, 0), 0.3, 0.7, phase=0.0).curvature(0.0))
    assert k0 == pytest.approx(0.3 / 0.7**2, rel=1e-10)
    # the points lie on the ellipse
    d = p - np.array(e.center)
    np.testing.assert_allclose((d[:, 1] / 0.3) ** 2 + (d[:, 2] / 0.7) ** 2, 1.0, atol=1e-12)


def test_ellipse_native_is_eq20() -> None:
    e = Ellipse((0, 0, 0), 0.3, 0.7)
    omega = math.pi / 4
    t = np.linspace(0, 8, 17)
    p, pd, pdd = e.native(t, omega)
    # x = 0.3 cos(pi t / 4), y (world z) = 0.7 sin(pi t / 4)
    np.testing.assert_allclose(p[:, 0], 0.3 * np.cos(omega * t), atol=1e-15)
    np.testing.assert_allclose(p[:, 2], 0.7 * np.sin(omega * t), atol=1e-15)
    np.testing.assert_allclose(p[:, 1], 0.0, atol=0)
    np.testing.assert_allclose(pd[:, 0], -0.3 * omega * np.sin(omega * t), atol=1e-15)
    np.testing.assert_allclose(pdd[:, 2], -0.7 * omega**2 * np.sin(omega * t), atol=1e-15)
    speed = np.linalg.norm(e.native(np.linspace(0, 8, 8001), omega)[1], axis=1)
    # tip speed 0.2356 .. 0.5498 m/s (omega a .. omega b)
    assert speed.min() == pytest.approx(0.3 * omega, abs=1e-12)
    assert speed.max() == pytest.approx(0.7 * omega, abs=1e-12)
    assert speed.min() == pytest.approx(0.2356, abs=1e-4)
    assert speed.max() == pytest.approx(0.5498, abs=1e-4)


def test_ellipse_wraps_arc_length() -> None:
    e = Ellipse((0, 0, 0), 0.3, 0.7)
    np.testing.assert_allclose(e.point(e.length + 0.5), e.point(0.5), atol=1e-12)
    np.testing.assert_allclose(e.point(e.length), e.point(0.0), atol=1e-12)


def test_circle_closed_forms() -> None:
    c = Circle((1.0, 0.0, 0.5), 0.2, u=(0, 1, 0), w=(0, 0, 1), phase=0.3)
    assert c.length == pytest.approx(2 * math.pi * 0.2)
    s = np.linspace(0, c.length, 9)
    p, tangent, curv = c.evaluate(s)
    np.testing.assert_allclose(np.linalg.norm(p - np.array(c.center), axis=1), 0.2, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(curv, axis=1), 1 / 0.2, rtol=1e-12)
    np.testing.assert_allclose(np.sum(tangent * curv, axis=1), 0.0, atol=1e-12)
    # the circle agrees with an ellipse of equal semi-axes
    e = Ellipse(c.center, 0.2, 0.2, u=c.u, w=c.w, phase=c.phase)
    for got, want in zip(c.evaluate(s), e.evaluate(s), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-12)
    t = np.array([0.0, 0.7])
    for got, want in zip(c.native(t, 1.3), e.native(t, 1.3), strict=True):
        np.testing.assert_allclose(got, want, atol=1e-15)


def test_line() -> None:
    line = Line((0, 0, 0), (0.3, 0.4, 0.0))
    assert line.length == pytest.approx(0.5)
    np.testing.assert_allclose(
        line.point([0, 0.25, 0.5, 0.9]), [[0, 0, 0], [0.15, 0.2, 0]] + [[0.3, 0.4, 0]] * 2
    )
    np.testing.assert_allclose(line.tangent(0.1), [0.6, 0.8, 0])
    np.testing.assert_allclose(line.curvature([0.1, 0.2]), 0.0)


def test_polyline() -> None:
    poly = Polyline(((0, 0, 0), (1, 0, 0), (1, 2, 0), (1, 2, 2)))
    assert poly.length == pytest.approx(5.0)
    np.testing.assert_allclose(
        poly.point([0.5, 1.0, 2.0, 3.5, 5.0]),
        [[0.5, 0, 0], [1, 0, 0], [1, 1, 0], [1, 2, 0.5], [1, 2, 2]],
    )
    np.testing.assert_allclose(poly.tangent([0.5, 2.0, 4.0]), [[1, 0, 0], [0, 1, 0], [0, 0, 1]])


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Ellipse((0, 0, 0), 0.0, 0.7), "semi-axis a must be positive"),
        (lambda: Ellipse((0, 0, 0), 0.3, 0.7, u=(1, 0, 0), w=(1, 0, 1)), "must be a unit"),
        (lambda: Ellipse((0, 0, 0), 0.3, 0.7, w=(1, 0, 0)), "must be orthogonal"),
        (lambda: Circle((0, 0), 0.2), "expected a finite 3-vector"),
        (lambda: Line((0, 0, 0), (0, 0, 0)), "start and end coincide"),
        (lambda: Polyline(((0, 0, 0),)), "needs at least 2 points"),
        (lambda: Polyline(((0, 0, 0), (1, 0, 0), (1, 0, 0))), "points 1 and 2 coincide"),
    ],
)
def test_invalid_paths(make, match: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match=match):
        make()


def test_arc_length_table_generic_curve() -> None:
    # parabola p(u) = (u, u^2): s(u) = (u sqrt(1 + 4u^2) + asinh(2u) / 2) / 2
    table = ArcLengthTable(lambda u: np.sqrt(1 + 4 * u * u), 2.0, cells=64)

    def exact(u: np.ndarray) -> np.ndarray:
        return (u * np.sqrt(1 + 4 * u * u) + np.arcsinh(2 * u) / 2) / 2

    u = np.linspace(0, 2, 33)
    np.testing.assert_allclose(table.arc_length(u), exact(u), atol=1e-13)
    np.testing.assert_allclose(table.parameter(exact(u)), u, atol=1e-13)
    assert table.length == pytest.approx(float(exact(np.array(2.0))), abs=1e-13)
