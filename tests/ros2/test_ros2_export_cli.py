"""``fdi export``: a run log or a dataset folder to ROS 2 bags, and its refusals."""

from __future__ import annotations

import numpy as np
import pytest

import fdi
from fdi.cli import main
from fdi.io import write_run
from fdi.ros2 import read_recording


def _log(tmp_path, make_run, name: str, seed: int):
    robot = fdi.Robot.load("arm2dof")
    rng = np.random.default_rng(seed)
    t = np.arange(50) * 1e-3
    run = make_run(
        t,
        2,
        name=name,
        q_meas=rng.normal(size=(50, 2)),
        metadata={"robot": "arm2dof", "joint_names": list(robot.joint_names)},
    )
    (tmp_path / "data" / "runs").mkdir(parents=True, exist_ok=True)
    return run, write_run(run, tmp_path / "data" / "runs" / f"{name}.mcap")


def test_export_one_log_and_a_dataset(tmp_path, make_run, capsys):
    run_a, log_a = _log(tmp_path, make_run, "a", 1)
    run_b, _ = _log(tmp_path, make_run, "b", 2)
    assert main(["export", str(log_a), "--ros2", str(tmp_path / "a.mcap")]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {tmp_path / 'a.mcap'}"
    rec = read_recording(tmp_path / "a.mcap", joints=("shoulder", "elbow"))
    np.testing.assert_array_equal(rec.q, run_a.q_meas)

    assert main(["export", str(tmp_path / "data"), "--ros2", str(tmp_path / "bags")]) == 0
    assert "wrote 2 bags under" in capsys.readouterr().out
    rec = read_recording(tmp_path / "bags" / "runs" / "b", joints=("shoulder", "elbow"))
    np.testing.assert_array_equal(rec.q, run_b.q_meas)
    assert (tmp_path / "bags" / "runs" / "b" / "metadata.yaml").is_file()


def test_export_distro_sets_the_bag_format_for_every_bag_of_a_dataset(tmp_path, make_run, capsys):
    from rosbags.rosbag2 import Reader

    _log(tmp_path, make_run, "a", 1)
    _log(tmp_path, make_run, "b", 2)
    args = ["export", str(tmp_path / "data"), "--ros2", str(tmp_path / "bags")]
    assert main([*args, "--distro", "jazzy"]) == 0
    for name in ("a", "b"):
        bag = tmp_path / "bags" / "runs" / name
        assert "version: 9\n" in (bag / "metadata.yaml").read_text()
        with Reader(bag) as reader:
            assert reader.ros_distro == "jazzy"
    assert (
        main(["export", str(tmp_path / "data" / "runs" / "a.mcap"), "--ros2", str(tmp_path / "h")])
        == 0
    )
    assert "version: 8\n" in (tmp_path / "h" / "metadata.yaml").read_text()
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main([*args[:3], str(tmp_path / "x"), "--distro", "iron"])
    assert stop.value.code == 2
    assert "invalid choice: 'iron'" in capsys.readouterr().err


def test_export_refusals_are_one_line_errors(tmp_path, make_run, capsys):
    _, log = _log(tmp_path, make_run, "a", 1)
    (tmp_path / "taken").mkdir()
    assert main(["export", str(log), "--ros2", str(tmp_path / "taken")]) == 2
    assert "taken: exists already" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "nope.mcap"), "--ros2", str(tmp_path / "o")]) == 2
    assert "no such run log or dataset folder" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["export", str(tmp_path / "empty"), "--ros2", str(tmp_path / "o")]) == 2
    assert "no .mcap run logs" in capsys.readouterr().err


def test_a_dataset_export_that_stopped_resumes_keeping_its_complete_bags(
    tmp_path, make_run, capsys
):
    _log(tmp_path, make_run, "a", 1)
    _, log_b = _log(tmp_path, make_run, "b", 2)
    bags = tmp_path / "bags"
    assert main(["export", str(tmp_path / "data"), "--ros2", str(bags)]) == 0
    capsys.readouterr()
    kept = (bags / "runs" / "a" / "a.mcap").stat().st_mtime_ns
    import shutil

    shutil.rmtree(bags / "runs" / "b")  # as an export stopped before its second bag
    assert main(["export", str(tmp_path / "data"), "--ros2", str(bags)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote 1 bags under {bags} (1 already there)"
    assert (bags / "runs" / "a" / "a.mcap").stat().st_mtime_ns == kept
    rec = read_recording(bags / "runs" / "b", joints=("shoulder", "elbow"))
    np.testing.assert_array_equal(rec.q, fdi.load_run(log_b).q_meas)
    (bags / "runs" / "b" / "metadata.yaml").unlink()  # something that is no bag is in the way
    assert main(["export", str(tmp_path / "data"), "--ros2", str(bags)]) == 2
    assert "is not a bag folder (no metadata.yaml)" in capsys.readouterr().err


def test_a_fault_at_the_final_rename_leaves_nothing_under_the_bag_name(
    tmp_path, make_run, capsys, monkeypatch
):
    import errno
    import os

    _, log = _log(tmp_path, make_run, "a", 1)
    out = tmp_path / "out"
    out.mkdir()

    def full(src, dst):  # noqa: ANN001, ANN202
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(dst))

    for name, call in (("b.mcap", "replace"), ("bag", "rename")):
        monkeypatch.setattr(os, call, full)
        code = main(["export", str(log), "--ros2", str(out / name)])
        monkeypatch.undo()
        err = capsys.readouterr().err.strip()
        assert code == 2
        assert err == f"fdi: error: {out / name}: cannot write: no space left on the device"
        assert list(out.iterdir()) == []  # no truncated bag, no temporary folder


def test_the_bag_is_written_beside_its_target_not_in_the_temporary_folder(
    tmp_path, make_run, monkeypatch
):
    import tempfile

    _, log = _log(tmp_path, make_run, "a", 1)

    def no_tmp(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202
        raise OSError(28, "No space left on device")  # a full /tmp: the target's disk is fine

    monkeypatch.setattr(tempfile, "mkdtemp", no_tmp)
    assert main(["export", str(log), "--ros2", str(tmp_path / "b.mcap")]) == 0
    rec = read_recording(tmp_path / "b.mcap", joints=("shoulder", "elbow"))
    np.testing.assert_array_equal(rec.q, fdi.load_run(log).q_meas)
