"""Logs of ``fdi.simulate``: complete before a run is handed on, as ``write_run`` writes."""

from __future__ import annotations

import pytest
from mcap.reader import make_reader

import fdi
from fdi.io import write_run
from fdi.robot import Robot
from fdi.scenario import Scenario
from fdi.sim.scene import scene_batches


def _scenarios(n: int) -> list[Scenario]:
    base = Scenario.load("paper-feasible").ideal().replace(duration=0.2, disturbances=())
    return [base.replace(name=f"run{i}", seed=i) for i in range(n)]


def _messages(path) -> int:
    with open(path, "rb") as f:
        return sum(1 for _ in make_reader(f).iter_messages())


def test_each_run_is_handed_on_in_order_once_its_log_reads_whole(tmp_path):
    seen = []

    def on_run(run):
        # the official reader reads the whole log at the moment the run is handed on
        seen.append((run.name, run.path, _messages(run.path)))

    runs = fdi.simulate(_scenarios(3), log_dir=tmp_path, on_run=on_run)
    assert [s[0] for s in seen] == ["run0", "run1", "run2"]
    assert [s[1] for s in seen] == [tmp_path / f"run{i}.mcap" for i in range(3)]
    assert [r.path for r in runs] == [s[1] for s in seen]
    # 200 steps on every per-step channel, and more: the count is that of the finished file
    assert all(s[2] == _messages(s[1]) and s[2] > 200 for s in seen)
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"run{i}.mcap" for i in range(3)]


def test_the_logs_are_the_bytes_write_run_gives_the_same_run(tmp_path):
    runs = fdi.simulate(_scenarios(2), log_dir=tmp_path / "sim")
    robot = Robot.load("arm2dof")
    (tmp_path / "again").mkdir()
    for run in runs:
        again = write_run(run, tmp_path / "again", extra=scene_batches(run, robot))
        assert again.read_bytes() == run.path.read_bytes()


def test_an_error_in_on_run_stops_the_call_and_leaves_only_complete_logs(tmp_path):
    from fdi.sim.simulate import LOG_THREADS

    called = []

    def on_run(run):
        called.append(run.name)
        raise RuntimeError(f"stop at {run.name}")

    with pytest.raises(RuntimeError, match="stop at run0"):
        fdi.simulate(_scenarios(LOG_THREADS + 2), log_dir=tmp_path, on_run=on_run)
    assert called == ["run0"]
    # run0's log and those whose writing had begun when run0 was handed on, each whole
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == [f"run{i}.mcap" for i in range(LOG_THREADS + 1)]
    for p in tmp_path.iterdir():
        assert fdi.load_run(p).n_steps == 200


def test_without_logs_the_runs_are_handed_on_in_order_with_no_path():
    seen = []
    fdi.simulate(_scenarios(3), on_run=lambda run: seen.append((run.name, run.path)))
    assert seen == [("run0", None), ("run1", None), ("run2", None)]
