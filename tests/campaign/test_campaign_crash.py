"""Crash safety: a campaign killed at any moment resumes to the dataset of an uninterrupted one.

Real processes: the campaign runs as ``python -m fdi.cli campaign run`` started
with subprocess and is killed with real signals (SIGKILL of the parent, SIGKILL
of one worker, SIGINT).
"""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import psutil
import pytest

from fdi.campaign import load_campaign, make_plan, run_campaign
from fdi.campaign.estimate import step_cost
from fdi.datasets import TIMING_COLUMNS
from fdi.io import EVENTS_TOPIC, McapLog

FDI = [sys.executable, "-m", "fdi.cli"]

SPEC = """
name = "crash"
scenario = "arm2dof-ideal"
duration = 1.0
seed = 11

[diagnosis]
enabled = false

[faults]
types = ["actuator_bias", "sensor_bias", "external_step", "sensor_freeze"]
joints = [1, 2]
sizes = [0.05]
sensor_sizes = [50.0]
onset = [0.3, 0.6]
onsets = 4
duration = 0.2

[nominal]
runs = 4
"""


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("crash")
    spec = tmp / "crash.toml"
    spec.write_text(SPEC)
    out = tmp / "reference"
    result = run_campaign(spec, out, workers=2, batch_size=4, progress=False)
    assert result.ok == len(make_plan(load_campaign(spec))) == 36
    return spec, out


def assert_same_dataset(a: Path, b: Path) -> None:
    """Same manifest (timing columns aside) and bit-identical messages in every run log.

    The git revision is left out too: the checkout the tests run from may gain a commit
    between the two campaigns (each run records the revision it was made with).
    """
    skip = [*TIMING_COLUMNS, "git_revision"]
    ma = pd.read_parquet(a / "manifest.parquet").drop(columns=skip)
    mb = pd.read_parquet(b / "manifest.parquet").drop(columns=skip)
    pd.testing.assert_frame_equal(ma, mb)
    files_a = sorted(p.name for p in (a / "runs").iterdir())
    assert files_a == sorted(p.name for p in (b / "runs").iterdir())
    assert len(files_a) == len(ma) and all(f.endswith(".mcap") for f in files_a)
    for file in ma["file"]:
        la, lb = McapLog(a / file), McapLog(b / file)
        ra, rb = la.read(), lb.read()
        assert ra.keys() == rb.keys()
        for topic in ra:
            assert np.array_equal(ra[topic].log_time, rb[topic].log_time)
            for name, arr in ra[topic].fields.items():
                assert arr.tobytes() == rb[topic].fields[name].tobytes(), (file, topic, name)
        assert la.read_messages(EVENTS_TOPIC) == lb.read_messages(EVENTS_TOPIC)


def _start(spec: Path, out: Path) -> subprocess.Popen:
    cmd = [*FDI, "campaign", "run", str(spec), "--out", str(out), "--workers", "2"]
    return subprocess.Popen(
        [*cmd, "--batch-size", "4"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def _wait_for_runs(out: Path, n: int, proc: subprocess.Popen, timeout: float = 120.0) -> int:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        done = len(list((out / "runs").glob("*.mcap"))) if (out / "runs").is_dir() else 0
        if done >= n:
            return done
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.01)
    raise AssertionError(f"fewer than {n} runs after {timeout} s")


def _children(pid: int) -> list[psutil.Process]:
    return [c for c in psutil.Process(pid).children() if "fdi.cli" in " ".join(c.cmdline())]


def test_sigkill_of_the_parent_halfway_resumes_to_the_same_dataset(reference, tmp_path):
    spec, ref = reference
    out = tmp_path / "killed"
    proc = _start(spec, out)
    done = _wait_for_runs(out, 18, proc)
    workers = _children(proc.pid)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    psutil.wait_procs(workers, timeout=30)  # they die with their parent
    assert not any(w.is_running() and w.status() != psutil.STATUS_ZOMBIE for w in workers)
    left = len(list((out / "runs").glob("*.mcap")))
    assert done <= left < 36, "kill the campaign halfway"
    result = run_campaign(spec, out, workers=2, batch_size=4, progress=False)
    assert result.skipped == left and result.ok == 36 - left and result.failed == 0
    assert not list((out / "runs").glob("*.partial"))
    assert_same_dataset(ref, out)


def test_sigkill_of_a_worker_loses_only_its_batch(reference, tmp_path):
    spec, ref = reference
    out = tmp_path / "worker"
    proc = _start(spec, out)
    _wait_for_runs(out, 8, proc)
    workers = _children(proc.pid)
    assert workers, "the pool's workers are children of the campaign"
    os.kill(workers[0].pid, signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stderr
    assert "36 runs made (36 ok" in stdout or "0 failed" in stdout
    assert_same_dataset(ref, out)


def test_sigint_stops_the_campaign_and_a_rerun_finishes_it(reference, tmp_path):
    spec, ref = reference
    out = tmp_path / "interrupted"
    proc = _start(spec, out)
    _wait_for_runs(out, 8, proc)
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "run the same command again to resume" in stderr
    partial = pd.read_parquet(out / "manifest.parquet")  # written for the runs done so far
    assert 8 <= len(partial) < 36 and (partial["status"] == "ok").all()
    again = subprocess.run(
        [*FDI, "campaign", "run", str(spec), "--out", str(out), "--resume", "--batch-size", "4"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert again.returncode == 0, again.stderr
    assert f"{len(list(partial['run_id']))} already complete" in again.stdout
    assert_same_dataset(ref, out)


def test_ctrl_c_keeps_every_finished_batch_and_resume_completes_the_rest(reference, tmp_path):
    # Ctrl-C as a terminal sends it: SIGINT to the whole process group, workers included.
    # The batches are sized by work (4 runs of 1 s per batch), not by --batch-size.
    spec, ref = reference
    out = tmp_path / "ctrl-c"
    proc = subprocess.Popen(
        [*FDI, "campaign", "run", str(spec), "--out", str(out), "--workers", "2"]
        + ["--batch-steps", "4000"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    _wait_for_runs(out, 4, proc)  # the first batch is complete
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1].startswith("fdi: interrupted; complete runs are kept")
    on_disk = sorted(p.name for p in (out / "runs").iterdir())
    assert all(name.endswith(".mcap") for name in on_disk), "no partial or failed file is left"
    kept = pd.read_parquet(out / "manifest.parquet")
    assert 4 <= len(kept) < 36 and (kept["status"] == "ok").all()
    assert sorted(Path(f).name for f in kept["file"]) == on_disk
    again = subprocess.run(
        [
            *FDI,
            "campaign",
            "run",
            str(spec),
            "--out",
            str(out),
            "--resume",
            "--batch-steps",
            "4000",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert again.returncode == 0, again.stderr
    assert f"{len(kept)} already complete" in again.stdout
    assert_same_dataset(ref, out)


@pytest.mark.slow
def test_ctrl_c_while_a_wide_batch_is_logged_keeps_all_its_runs(reference, tmp_path):
    # Default batches: the 36 runs shared by 2 workers, 2 batches of 18 in plan order.
    # Ctrl-C (SIGINT to the process group) once the first log of a batch is written: its
    # loop has ended, so all 18 of its runs are complete and all are kept; a batch still
    # in its loop is dropped whole. So the kept runs are whole batches, never part of one.
    spec, ref = reference
    out = tmp_path / "wide"
    proc = subprocess.Popen(
        [*FDI, "campaign", "run", str(spec), "--out", str(out), "--workers", "2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    _wait_for_runs(out, 1, proc)
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 130, stderr
    assert "Traceback" not in stderr
    assert stderr.strip().splitlines()[-1].startswith("fdi: interrupted; complete runs are kept")
    on_disk = sorted(p.name for p in (out / "runs").iterdir())
    assert all(name.endswith(".mcap") for name in on_disk), "no partial or failed file is left"
    kept = {int(name[:5]) for name in on_disk}
    batches = [set(range(0, 18)), set(range(18, 36))]
    assert kept in (batches[0], batches[1], batches[0] | batches[1]), sorted(kept)
    manifest = pd.read_parquet(out / "manifest.parquet")
    assert sorted(Path(f).name for f in manifest["file"]) == on_disk
    assert (manifest["status"] == "ok").all()
    result = run_campaign(spec, out, workers=2, progress=False)
    assert result.skipped == len(kept) and result.ok == 36 - len(kept) and result.failed == 0
    assert_same_dataset(ref, out)
    # a campaign that finished left this machine's figures for the next estimates
    cost = step_cost("arm2dof", 2)
    assert cost.source == "campaign" and cost.detail.startswith("measured on this machine by")
    assert "campaign crash (" in cost.detail
