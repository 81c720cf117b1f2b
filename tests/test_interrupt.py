"""Ctrl-C (a real SIGINT to a real process) is one line and exit 130 at every moment."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

FDI = [sys.executable, "-m", "fdi.cli"]
ROOT = Path(__file__).resolve().parents[1]


def _mapped(pid: int, name: str) -> bool:
    try:
        return name in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def _start_and_interrupt(
    args: list[str], after_import_s: float, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess:
    """Start ``fdi ARGS``, wait until it is loading Pinocchio (inside ``import fdi``), then
    ``after_import_s`` more, and send SIGINT."""
    proc = subprocess.Popen(
        FDI + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT, env=env
    )
    deadline = time.monotonic() + 60.0
    while not _mapped(proc.pid, "pinocchio") and proc.poll() is None:
        if time.monotonic() > deadline:
            proc.kill()
            pytest.fail("the command never loaded Pinocchio")
        time.sleep(0.002)
    time.sleep(after_import_s)
    sent = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    return subprocess.CompletedProcess(
        proc.args, proc.returncode, out, f"{err}|{time.monotonic() - sent:.2f}"
    )


needs_proc = pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs /proc")


@needs_proc
@pytest.mark.parametrize("after", [0.0, 0.5])
def test_ctrl_c_while_the_package_imports_is_one_line(tmp_path: Path, after: float) -> None:
    done = _start_and_interrupt(["run", "arm2dof-ideal", "--out", str(tmp_path)], after)
    err, _ = done.stderr.rsplit("|", 1)
    # 130, or ended by the signal itself after its line (a shell shows 130 for both)
    assert done.returncode in (130, -signal.SIGINT) and err == "fdi: interrupted\n"
    assert not list(tmp_path.iterdir())


@needs_proc
@pytest.mark.slow
@pytest.mark.parametrize("after", [1.0, 1.5, 2.0, 2.5, 3.5])
@pytest.mark.parametrize("command", ["run", "calibrate"])
def test_ctrl_c_at_any_moment_of_a_command_is_one_line(
    tmp_path: Path, after: float, command: str
) -> None:
    args = {
        "run": ["run", "arm2dof-nominal", "--out", str(tmp_path)],
        # 100 + 60 fault-free runs: about 10 s on a free core, so that 3.5 s after the
        # imports is still inside the command (the scenario's own 4 + 8 take 4 s)
        "calibrate": [
            "calibrate",
            "arm2dof-ideal",
            "--no-cache",
            "--runs",
            "100",
            "--holdout-runs",
            "60",
            "--out",
            str(tmp_path / "c.toml"),
        ],
    }[command]
    done = _start_and_interrupt(args, after)
    err, took = done.stderr.rsplit("|", 1)
    # one line each: the warnings the command gave before it, then the interruption
    *before, last = err.splitlines()
    # 130, or ended by the signal itself after its line (a shell shows 130 for both)
    assert done.returncode in (130, -signal.SIGINT) and last == "fdi: interrupted"
    assert all(line.startswith("fdi: warning: ") for line in before), before
    assert float(took) < 20.0  # stopped, not run to the end


@needs_proc
@pytest.mark.slow
@pytest.mark.parametrize("after", [1.5, 2.0, 2.5, 3.0])
def test_ctrl_c_while_the_kernels_compile_is_one_line(tmp_path: Path, after: float) -> None:
    # an empty numba cache: the kernels compile for seconds, and numba's compiler swallows
    # a KeyboardInterrupt raised in its ctypes callbacks (then fails with a RuntimeError,
    # or runs on to the end with exit 0)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"))
    args = ["calibrate", "arm2dof-ideal", "--no-cache", "--out", str(tmp_path / "c.toml")]
    done = _start_and_interrupt(args, after, env)
    err, _ = done.stderr.rsplit("|", 1)
    *before, last = err.splitlines()
    assert (done.returncode, last) == (130, "fdi: interrupted")
    assert all(line.startswith("fdi: warning: ") for line in before), before
    assert not (tmp_path / "c.toml").exists()


def test_an_import_that_swallows_ctrl_c_is_interrupted_after_it(tmp_path: Path) -> None:
    # A module that catches BaseException around a slow import, as trimesh does.
    (tmp_path / "swallower.py").write_text(
        textwrap.dedent(
            """
            import time
            try:
                time.sleep(2.0)
            except BaseException:
                pass
            """
        )
    )
    script = textwrap.dedent(
        """
        import sys
        from fdi import _interrupt
        print("ready", flush=True)
        try:
            _interrupt.import_module("swallower")
        except KeyboardInterrupt:
            print("interrupted after the import:", "swallower" in sys.modules)
        else:
            print("not interrupted")
        """
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", script],
        stdout=subprocess.PIPE,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": f"{tmp_path}:{ROOT}", "PATH": "/usr/bin:/bin"},
    )
    assert proc.stdout is not None
    assert proc.stdout.readline() == "ready\n"
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert out == "interrupted after the import: True\n"
