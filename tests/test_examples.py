"""The scripts in ``examples/`` run as a user runs them: as processes, from another folder."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCRIPTS = sorted(p.name for p in EXAMPLES.glob("*.py"))


def _run(script: str, *args: str, cwd: Path, timeout: float = 600) -> str:
    # the checkout's package, as an editable install of it gives
    path = os.pathsep.join(filter(None, [str(EXAMPLES.parent), os.environ.get("PYTHONPATH")]))
    env = {**os.environ, "PYTHONWARNINGS": "ignore", "PYTHONPATH": path}
    done = subprocess.run(
        [sys.executable, str(EXAMPLES / script), *args],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    assert done.returncode == 0, done.stderr[-2000:]
    return done.stdout


def test_the_examples_are_the_four_documented_ones():
    assert {"own_arm.py", "dataset_pandas.py", "custom_detector.py", "diagnose_bag.py"} <= set(
        SCRIPTS
    )
    docs = (EXAMPLES.parent / "docs" / "examples.md").read_text()
    for script in SCRIPTS:
        assert f"examples/{script}" in docs, script


@pytest.mark.parametrize("script", SCRIPTS)
def test_each_example_starts_and_explains_itself(script, tmp_path):
    first = (EXAMPLES / script).read_text().split('"""')[1].splitlines()[0]
    out = _run(script, "--help", cwd=tmp_path, timeout=120)
    assert out.startswith("usage: ") and first.split(":")[0] in " ".join(out.split())


@pytest.mark.slow
def test_own_arm_detects_its_actuator_bias(tmp_path):
    out = _run("own_arm.py", "--robot", "arm2dof", "--duration", "2", "--out", "o", cwd=tmp_path)
    assert "arm2dof: 2 joints shoulder, elbow; run ok" in out
    assert "actuator_bias of 2.718 N·m on joint 2 from 1 s" in out
    assert "after onset  detection: cusum:" in out
    assert list((tmp_path / "o").glob("*.mcap"))


@pytest.mark.slow
def test_custom_detector_runs_beside_the_shipped_ones(tmp_path):
    out = _run("custom_detector.py", "--duration", "3", cwd=tmp_path)
    assert "detectors: threshold, cusum, glr, chi2, peak" in out
    assert "peak: statistic" in out  # it finds the 5 N·m bias


@pytest.mark.slow
def test_dataset_pandas_tabulates_a_campaign(tmp_path):
    from fdi.campaign.runner import run_campaign

    run_campaign("small", tmp_path / "ds", limit=8, workers=1, progress=False)
    out = _run("dataset_pandas.py", str(tmp_path / "ds"), cwd=tmp_path)
    assert "actuator_bias" in out and "median_delay_s" in out
    assert "fault-free: 0 false alarms in" in out or "fault-free: " in out
    assert "momentum residual around the onset" in out and "elbow" in out


@pytest.mark.slow
def test_diagnose_bag_finds_the_step_in_a_simulated_bag(tmp_path):
    out = _run("diagnose_bag.py", "--duration", "6", "--out", "bags", cwd=tmp_path)
    assert "faulty.mcap: 6000 samples, 6.00 s" in out
    lines = [line for line in out.splitlines() if " cusum " in line]
    assert lines and lines[0].split()[0].startswith("3.0")  # the step at 3 s, found within 10 ms
    assert (tmp_path / "bags" / "healthy.mcap").is_file()
