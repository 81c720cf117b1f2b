"""Slow plans remembered on disk: numeric-IK references and URDF checks, by content."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import fdi.sim.plan as sim_plan
import fdi.sim.reference_cache as reference_cache
from fdi._urdf_check import check_urdf
from fdi.errors import RobotLoadError
from fdi.robot import Robot
from fdi.scenario import Scenario
from fdi.sim.plan import plan_reference

ROOT = Path(__file__).resolve().parents[2]


def test_a_numeric_ik_reference_is_planned_once_and_read_back_bit_for_bit(
    tmp_path, monkeypatch, ur5
) -> None:
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path))
    # every plan is worth keeping here: 500 IK solves take 40-90 ms, about the 50 ms
    # below which a plan is not stored
    monkeypatch.setattr(reference_cache, "_WORTH_S", 0.0)
    s = Scenario.load("ur5-nominal").replace(duration=0.5)
    first = plan_reference(s, ur5)
    entries = list((tmp_path / "references").glob("*.pickle"))
    assert len(entries) == 1
    sim_plan._PLANNED.clear()

    def replan(*args: object) -> None:
        raise AssertionError("planned again")

    monkeypatch.setattr(sim_plan, "_plan", replan)
    again = plan_reference(s, ur5)
    for name in ("q", "qd", "qdd", "x_nominal"):
        assert getattr(again, name).tobytes() == getattr(first, name).tobytes()
    assert again.violations == first.violations and again.events == first.events
    # another trajectory or time grid is another entry (planned, so here it raises)
    other = s.replace(trajectory=dataclasses.replace(s.trajectory, phase_deg=45.0))
    with pytest.raises(AssertionError, match="planned again"):
        plan_reference(other, ur5)
    with pytest.raises(AssertionError, match="planned again"):
        plan_reference(s.replace(duration=0.4), ur5)
    # a truncated entry is planned again, not read
    monkeypatch.undo()
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(reference_cache, "_WORTH_S", 0.0)
    sim_plan._PLANNED.clear()
    entries[0].write_bytes(entries[0].read_bytes()[:100])
    redone = plan_reference(s, ur5)
    assert np.array_equal(redone.q, first.q)


def test_a_plan_faster_than_the_threshold_is_not_stored(tmp_path, monkeypatch, ur5) -> None:
    monkeypatch.setenv("FDI_CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(reference_cache, "_WORTH_S", 1e9)
    sim_plan._PLANNED.clear()
    plan_reference(Scenario.load("ur5-nominal").replace(duration=0.2), ur5)
    assert not list((tmp_path / "references").glob("*.pickle"))


def test_a_checked_urdf_is_not_read_again_but_a_changed_one_is(tmp_path) -> None:
    env = {**os.environ, "FDI_CACHE_DIR": str(tmp_path / "cache")}
    code = (
        "import sys; from fdi.robot import Robot; r = Robot.load('arm2dof'); "
        "print(r.nv, 'yourdfpy' in sys.modules)"
    )
    runs = [
        subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, env=env, cwd=ROOT
        )
        for _ in range(2)
    ]
    assert [r.stdout.split() for r in runs] == [["2", "True"], ["2", "False"]], runs[1].stderr
    # the same name with other bytes: checked again, and its error named
    urdf = tmp_path / "arm.urdf"
    text = Robot.load("arm2dof").urdf_path.read_text()
    urdf.write_text(text)
    os.environ["FDI_CACHE_DIR"], old = str(tmp_path / "cache"), os.environ.get("FDI_CACHE_DIR")
    try:
        assert check_urdf(urdf).robot_name == check_urdf(urdf).robot_name
        urdf.write_text(text.replace('effort="', 'effort="-', 1))
        with pytest.raises(RobotLoadError, match=r"arm\.urdf:\d+: .*effort"):
            check_urdf(urdf)
    finally:
        if old is None:
            os.environ.pop("FDI_CACHE_DIR")
        else:
            os.environ["FDI_CACHE_DIR"] = old
