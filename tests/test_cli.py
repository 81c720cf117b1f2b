import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fdi import _toml
from fdi.cli import main
from fdi.io import load_run
from fdi.scenario import Scenario

FDI = [sys.executable, "-m", "fdi.cli"]


def _short_scenario(tmp_path: Path, **changes) -> Path:
    """A 0.6 s copy of paper-feasible written as TOML (the three disturbances included)."""
    d = Scenario.load("paper-feasible").ideal().to_dict()
    d.update(duration=0.6, name="short", **changes)
    d["disturbance"] = d.pop("disturbances")
    d.pop("faults")
    path = tmp_path / "short.toml"
    path.write_text(_toml.dumps(d))
    return path


_VARIANTS = (
    "fuzzy_pid",  # the scenario's own: observer error rate, gains adapted
    "pid",
    "fuzzy-measured",
    "fuzzy-observer",
    "fuzzy-observer-e",
    "pid-adapt",
    "fuzzy-measured-adapt",
    "fuzzy-observer-e-adapt",
)


def test_run_writes_logs_figures_and_json(tmp_path, capsys):
    spec = _short_scenario(tmp_path)
    out = tmp_path / "out"
    assert main(["run", str(spec), "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    names = [f"short-{v}" for v in _VARIANTS]
    assert list(result["runs"]) == names
    for name, info in result["runs"].items():
        assert info["status"] == "ok"
        assert Path(info["file"]) == out / f"{name}.mcap" and Path(info["file"]).is_file()
        assert info["metrics"]["n_steps"] == 600
    figures = sorted(Path(f).name for f in result["figures"])
    assert figures == sorted(
        [
            "adaptation_joint1.png",
            "adaptation_joint2.png",
            "controller_output.png",
            "gains.png",
            "paths.png",
            "tracking_error.png",
            *(f"diagnosis_{n}{z}.png" for n in names for z in ("", "_zoom")),
        ]
    )
    rows = result["diagnosis"]
    assert {(r["run"], r["fault"], r["joint"]) for r in rows} == {
        (run, fault, joint)
        for run in names
        for fault in ("actuator_bias", "sensor_bias")
        for joint in ("shoulder", "elbow")
    }
    assert all(r["detected"] == "yes" for r in rows)
    keys = [row["key"] for row in result["comparison"]]
    assert "rmse_m" in keys and any("recovery" in k for k in keys)
    rmse = next(r for r in result["comparison"] if r["key"] == "rmse_m")["values"]
    assert rmse["short-fuzzy_pid"] == result["runs"]["short-fuzzy_pid"]["metrics"]["rmse_m"]
    # the fixed PID's gains do not move; the observer's error rate moves the fuzzy gains less
    kp = next(r for r in result["comparison"] if r["key"] == "gain_jitter[0][Kp]")["values"]
    assert kp["short-pid"] == 0.0
    assert kp["short-fuzzy-observer"] < kp["short-fuzzy-measured"] / 2
    assert kp["short-fuzzy-observer-e"] < kp["short-fuzzy-observer"]

    # The same content as text: one line per variant.
    assert main(["run", str(spec), "--out", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert "RMSE away mm" in text and "elbow Kd jit" in text and "log: " in text
    lines = text.splitlines()
    for name in names:
        assert any(line.startswith(f"{name} ") for line in lines), name


def test_run_of_a_measured_rate_fuzzy_pid_compares_with_the_fixed_pid_only(tmp_path, capsys):
    spec = _short_scenario(tmp_path, controller={"kind": "fuzzy_pid"}, diagnosis={})
    assert main(["run", str(spec), "--out", str(tmp_path), "--no-figures", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert set(result["runs"]) == {"short-fuzzy_pid", "short-pid"}


def test_inspect_lists_channels_counts_and_metadata(tmp_path, capsys):
    spec = _short_scenario(tmp_path)
    assert main(["run", str(spec), "--out", str(tmp_path), "--no-figures", "--no-compare"]) == 0
    capsys.readouterr()
    log = tmp_path / "short-fuzzy_pid.mcap"
    assert main(["inspect", str(log), "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    counts = {c["topic"]: c["count"] for c in info["channels"]}
    topics = ("/reference", "/joint_state/true", "/joint_state/measured", "/torque", "/gains")
    for topic in (*topics, "/faults/labels", "/residual/momentum", "/observer/kalman"):
        assert counts[topic] == 600
    events = load_run(log).events
    assert counts["/events"] == len(events)
    assert sum(e.kind.startswith("disturbance") for e in events) == 6
    assert info["start_time_ns"] > 0 and info["duration_s"] == pytest.approx(0.599)
    assert main(["inspect", str(log)]) == 0
    text = capsys.readouterr().out
    assert "/torque" in text and "600 messages" in text


def test_robots_and_scenarios(capsys):
    assert main(["robots", "--json"]) == 0
    robots = json.loads(capsys.readouterr().out)
    assert {"arm2dof", "ur5", "panda"} <= set(robots)
    assert main(["scenarios"]) == 0
    assert "paper-feasible" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["run", "nosuch"],
            "fdi: error: unknown scenario 'nosuch'; shipped scenarios: arm2dof-ideal, arm2dof",
        ),
        (["inspect", "missing.mcap"], "fdi: error: missing.mcap: no such run log"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, message):
    proc = subprocess.run(FDI + args, capture_output=True, text=True, check=False)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(message)
    assert "Traceback" not in proc.stderr


def test_figure_workers_below_one_is_refused_before_any_run(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", "arm2dof-nominal", "--figure-workers", "0", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err == "fdi: error: figure-workers: --figure-workers must be >= 1, got 0\n"
    assert not out.exists()


def test_bad_scenario_key_names_it(tmp_path, capsys):
    spec = _short_scenario(tmp_path)
    spec.write_text(spec.read_text().replace("[sensors]", "[sensors]\nnoise = 1.0"))
    assert main(["run", str(spec), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "sensors.noise: unknown key 'noise'" in err and "short.toml" in err


@pytest.mark.parametrize("command", [[], ["run"], ["robots"], ["scenarios"], ["inspect"]])
def test_help_everywhere(command):
    proc = subprocess.run(FDI + command + ["--help"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0 and "usage: fdi" in proc.stdout


def test_a_closed_stdout_ends_the_command_quietly():
    # `fdi robots | head -1`: the reader is gone before fdi writes
    read, write = os.pipe()
    os.close(read)
    try:
        proc = subprocess.run(
            [*FDI, "robots"], stdout=write, stderr=subprocess.PIPE, text=True, timeout=120
        )
    finally:
        os.close(write)
    assert proc.stderr == "" and proc.returncode == 141


def test_ctrl_c_during_run_is_one_line_and_exit_130_keeping_finished_logs(tmp_path):
    # Two 10 s runs, one after the other (fuzzy PID, then the fixed PID); Ctrl-C (SIGINT
    # to the process group, as a terminal sends it) once the first log is complete.
    d = Scenario.load("arm2dof-nominal").ideal().to_dict()
    d["name"] = "long"
    d["diagnosis"] = {"enabled": False}
    spec = tmp_path / "long.toml"
    spec.write_text(_toml.dumps(d))
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*FDI, "run", str(spec), "--out", str(out), "--no-figures"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    first = out / "long-fuzzy_pid.mcap"
    deadline = time.monotonic() + 240
    while not first.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() < deadline, "the first run never finished"
        time.sleep(0.005)
    os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stderr.strip().splitlines() == ["fdi: interrupted"]
    # no .partial; the second log too when it was complete before the signal arrived (the
    # two runs are simulated together and their logs written one after the other)
    names = sorted(p.name for p in out.iterdir())
    assert names in (["long-fuzzy_pid.mcap"], ["long-fuzzy_pid.mcap", "long-pid.mcap"])
    for name in names:
        assert load_run(out / name).n_steps == 10_000
