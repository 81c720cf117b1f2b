from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import matplotlib.image as mpimg
import numpy as np
import pytest
from factories import make_run

from fdi.analysis import (
    FIGURE_FILES,
    path_plane,
    paths_figure,
    plot_paths,
    tracking_error_figure,
    write_figures,
)
from fdi.errors import ConfigError
from fdi.records import Event, Run

L1, L2 = 0.5, 0.3  # arm2dof link lengths, m


def _fk(q: np.ndarray) -> np.ndarray:
    # planar 2R in world x-z: x = l1 c1 + l2 c12, z = l1 s1 + l2 s12
    x = L1 * np.cos(q[:, 0]) + L2 * np.cos(q[:, 0] + q[:, 1])
    z = L1 * np.sin(q[:, 0]) + L2 * np.sin(q[:, 0] + q[:, 1])
    return np.stack([x, np.zeros_like(x), z], axis=1)


def _ik(p: np.ndarray) -> np.ndarray:
    x, z = p[:, 0], p[:, 2]
    q2 = np.arccos((x**2 + z**2 - L1**2 - L2**2) / (2 * L1 * L2))
    q1 = np.arctan2(z, x) - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    return np.stack([np.unwrap(q1), q2], axis=1)


def seed_like_runs() -> dict[str, Run]:
    """The seed's ellipse over 8 s at 1 ms with three 50 ms step disturbances."""
    dt = 1e-3
    t = np.arange(8000) * dt
    w = np.pi / 4
    ref = np.stack([0.3 * np.cos(w * t), np.zeros_like(t), 0.7 * np.sin(w * t)], axis=1)
    q_ref = _ik(ref)
    onsets = {"reference": 0.15, "actuator": 0.25, "sensor": 0.35}
    runs = {}
    for name, scale, tau_d in (("fuzzy", 1.0, 0.012), ("fixed", 1.6, 0.025)):
        err = scale * 2e-4 * np.stack([np.sin(2 * w * t), np.cos(w * t)], axis=1)
        events = []
        for k, (point, on) in enumerate(onsets.items()):
            off = on + 0.05
            amp = scale * 4e-3 * (1 + k) * np.array([1.0, -0.5])
            during = (t >= on) & (t < off)
            err[during] += amp * (1 - np.exp(-(t[during] - on) / tau_d))[:, None]
            after = t >= off
            err[after] += (
                amp * (1 - np.exp(-0.05 / tau_d)) * np.exp(-(t[after] - off) / tau_d)[:, None]
            )
            joint = None if point == "reference" else "joint1"
            events += [
                Event(on, "disturbance_onset", joint, 0.01, point, channel=point),
                Event(off, "disturbance_end", joint, 0.0, point, channel=point),
            ]
        q = q_ref - err
        tau = 20 * np.stack([np.cos(q[:, 0]), np.cos(q.sum(axis=1))], axis=1) + 300 * err
        gains = np.broadcast_to(np.array([[300.0, 50.0, 20.0], [200.0, 30.0, 10.0]]), (8000, 2, 3))
        if name == "fuzzy":
            gains = gains + np.abs(err)[:, :, None] * np.array([2e4, 5e3, 1e3])
        runs[name] = make_run(
            t,
            name=f"paper-{name}",
            q=q,
            q_meas=q,
            q_ref=q_ref,
            tau_cmd=tau,
            tau_applied=tau,
            gains=np.array(gains),
            ee_pos=_fk(q),
            ee_ref=ref,
            events=events,
        )
    return runs


@pytest.fixture(scope="module")
def runs() -> dict[str, Run]:
    return seed_like_runs()


def test_fk_ik_round_trip_of_the_synthetic_reference(runs):
    run = runs["fuzzy"]
    assert np.max(np.abs(_fk(run.q_ref) - run.ee_ref)) < 1e-12


@pytest.mark.parametrize(
    ("plane", "expected"), [((0, 2), (0, 2)), ((0, 1), (0, 1)), ((2, 1), (1, 2))]
)
def test_path_plane_picks_the_two_axes_of_largest_spread(plane, expected):
    s = np.linspace(0, 2 * np.pi, 500)
    p = np.full((500, 3), 0.4)
    p[:, plane[0]] = 0.3 * np.cos(s)
    p[:, plane[1]] = 0.7 * np.sin(s)
    third = 3 - sum(expected)
    p[:, third] += 1e-3 * np.sin(3 * s)  # small out-of-plane motion
    assert path_plane(p) == expected


def test_path_plane_rejects_bad_shapes():
    with pytest.raises(ConfigError, match=r"expected positions of shape \(n, 3\), got \(4, 2\)"):
        path_plane(np.zeros((4, 2)))
    with pytest.raises(ConfigError, match="no finite position"):
        path_plane(np.full((4, 3), np.nan))


def test_paths_figure_draws_the_x_z_plane_of_arm2dof(runs):
    fig = paths_figure(runs)
    full, zoom = fig.axes
    assert (full.get_xlabel(), full.get_ylabel()) == ("x (m)", "z (m)")
    ref = full.get_lines()[0]
    assert ref.get_label() == "reference"
    # reference line is the ellipse in (x, z): x in [-0.3, 0.3], z in [-0.7, 0.7]
    assert np.max(ref.get_xdata()) == pytest.approx(0.3, abs=1e-6)
    assert np.max(ref.get_ydata()) == pytest.approx(0.7, abs=1e-6)
    assert [ln.get_label() for ln in full.get_lines()[1:3]] == ["fuzzy", "fixed"]
    assert "Zoom" in zoom.get_title()


def test_paths_figure_follows_an_x_y_path(runs):
    run = runs["fixed"]
    swapped = Run(
        **{**run.__dict__, "ee_ref": run.ee_ref[:, [0, 2, 1]], "ee_pos": run.ee_pos[:, [0, 2, 1]]}
    )
    ax = paths_figure({"xy": swapped}).axes[0]
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x (m)", "y (m)")


def test_error_figure_decimates_but_keeps_the_peak(runs):
    fig = tracking_error_figure(runs)
    full = fig.axes[0]
    line = next(ln for ln in full.get_lines() if ln.get_label() == "fixed")
    y = np.asarray(line.get_ydata())
    e = np.linalg.norm(runs["fixed"].ee_error, axis=1) * 1e3
    assert y.size < e.size
    assert np.max(y) == pytest.approx(np.max(e), rel=1e-12)
    assert full.get_ylabel() == "error (mm)" and full.get_xlabel() == "time (s)"
    # three shaded disturbance windows with one legend entry per injection point
    labels = [h.get_label() for h in full.get_legend().legend_handles]
    assert labels == [
        "fuzzy",
        "fixed",
        "reference disturbance",
        "actuator disturbance",
        "sensor disturbance",
    ]


def test_write_figures_writes_png_files_of_the_expected_size(runs, tmp_path):
    paths = write_figures(runs, tmp_path / "figs")
    assert [p.name for p in paths] == list(FIGURE_FILES.values())
    # width x height in pixels at 100 dpi for a 2-joint run with disturbances (the
    # widths include the 2.3 in margin of the legend right of the axes)
    expected = {
        "paths.png": (1330, 550),
        "tracking_error.png": (1230, 700),
        "controller_output.png": (1430, 590),
        "gains.png": (1430, 620),
    }
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        img = mpimg.imread(p)
        assert (img.shape[1], img.shape[0]) == expected[p.name]
        assert img.shape[2] == 4
        assert float(np.std(img[..., :3])) > 0.05  # not blank


def test_figures_without_disturbances_drop_the_zoom(tmp_path):
    run = seed_like_runs()["fixed"]
    run.events = []
    fig = paths_figure([run])
    assert len(fig.axes) == 1
    assert fig.axes[0].get_lines()[1].get_label() == "paper-fixed"
    out = plot_paths([run], tmp_path / "p.png")
    assert mpimg.imread(out).shape[:2] == (550, 1330)


def test_empty_runs_are_rejected(tmp_path):
    with pytest.raises(ConfigError, match="no runs to plot"):
        write_figures({}, tmp_path)


def test_plotting_never_imports_pyplot(tmp_path):
    code = (
        "import sys, numpy as np\n"
        "from fdi.analysis import plot_tracking_error\n"
        "from fdi.records import Run\n"
        "t = np.arange(10) * 1e-3; z2 = np.zeros((10, 1)); z3 = np.zeros((10, 3))\n"
        "r = Run('r', t, z2, z2, z2, z2, z2, z2, z2, z2, z2, np.zeros((10, 1, 3)), z3, z3)\n"
        f"plot_tracking_error([r], {str(tmp_path / 'e.png')!r})\n"
        "print('matplotlib.pyplot' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_figures_drawn_in_worker_processes_are_the_same_files(runs, tmp_path):
    serial = write_figures(runs, tmp_path / "one")
    forked = write_figures(runs, tmp_path / "two", workers=2)
    assert [p.name for p in forked] == [p.name for p in serial]
    assert [p.parent for p in forked] == [tmp_path / "two"] * len(serial)
    for a, b in zip(serial, forked, strict=True):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_figure_pool_keeps_job_order_and_raises_a_job_error_here(tmp_path):
    from fdi.analysis.figures_pool import run_jobs

    def write(name: str) -> Path:
        if name == "bad":
            raise ConfigError("cannot draw bad", key="figure")
        path = tmp_path / f"{name}-{os.getpid()}.txt"
        path.write_text(name)
        return path

    names = ["a", "b", "c", "d", "e"]
    paths = run_jobs([(write, (n,), {}) for n in names], workers=2)
    assert [p.read_text() for p in paths] == names
    assert all(p.name.split("-")[1] != f"{os.getpid()}.txt" for p in paths), "drawn in workers"
    with pytest.raises(ConfigError, match="cannot draw bad"):
        run_jobs([(write, (n,), {}) for n in ["a", "bad", "c"]], workers=2)
    with pytest.raises(ConfigError, match="workers: must be an integer >= 1, got 0"):
        run_jobs([(write, ("a",), {})], workers=0)
