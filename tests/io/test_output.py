"""The output discipline: names confined to the folder, files whole or not at all, one-line errors.

A full disk and a read-only folder are real small tmpfs mounts where the tests
may mount (root); elsewhere those tests are skipped. A fault inside a replace is
injected at ``os.replace``, and a write fault is a real file-size limit
(``RLIMIT_FSIZE``, as ``ulimit -f``) in a subprocess.
"""

from __future__ import annotations

import errno
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from factories import make_run, tmpfs

import fdi
from fdi import _output
from fdi._data import data_dir
from fdi.cli import main
from fdi.errors import ConfigError, FdiError, OutputError
from fdi.identify import FitReport, IdentifiedModel
from fdi.scenario import Scenario

HOSTILE = {
    "/tmp/x/abs": "absolute path",
    "../../escaped": "'..'",
    "sub/name": "path separator",
    "back\\slash": "path separator",
    "nul\x00name": "NUL",
    "..": "names a folder",
    "": "empty",
    "tab\tname": "control character",
}

BOX = (1.0, 0.1, 0.0, 0.0, 0.13 / 12, 0.0, 0.10 / 12 + 0.01, 0.0, 0.0, 0.05 / 12 + 0.01)


def _model(coulomb: float = 2.0) -> IdentifiedModel:
    report = FitReport(
        rms_before=(1.0, 2.0),
        rms_after=(0.1, 0.2),
        rank=10,
        n_params=24,
        condition_number=6.0,
        samples=100,
        runs=("r",),
        torque_sources=("tau_applied",),
        cutoff_hz=20.0,
        ridge=1e-5,
    )
    return IdentifiedModel(
        robot="arm2dof",
        joint_names=("shoulder", "elbow"),
        links=("upper_arm", "forearm"),
        inertial=(BOX, BOX),
        viscous=(1.0, 0.5),
        coulomb=(coulomb, 0.0),
        v_s=0.01,
        report=report,
    )


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(_output.PARTIAL))


# -- names ------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", [n for n in HOSTILE if n])
def test_a_hostile_scenario_name_is_refused_with_the_name_and_the_reason(name: str) -> None:
    base = Scenario.load("arm2dof-ideal")
    with pytest.raises(ConfigError) as info:
        base.replace(name=name)
    text = str(info.value)
    assert repr(name) in text and HOSTILE[name] in text and "\n" not in text


def test_an_empty_name_is_refused_where_it_would_name_a_log(tmp_path: Path) -> None:
    unnamed = Scenario.load("arm2dof-ideal").replace(name="")  # a key, not a file name
    with pytest.raises(ConfigError, match="scenario name '' cannot be a file name: it is empty"):
        fdi.simulate(unnamed, log_dir=tmp_path / "R")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["/abs", "nul\x00name", ".."])
def test_write_run_refuses_a_run_name_that_leaves_the_folder(tmp_path: Path, name: str) -> None:
    run = make_run(np.arange(3) * 1e-3, name=name)
    with pytest.raises(ConfigError, match=HOSTILE.get(name, "absolute path")):
        fdi.write_run(run, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_fdi_run_with_an_escaping_name_writes_nothing_outside_out(tmp_path: Path, capsys) -> None:
    victim = tmp_path / "victim"
    victim.write_text("keep me")
    text = (data_dir("datasets") / "arm2dof-ideal.toml").read_text()
    for name in (str(victim), "../../escaped"):
        lines = [f'name = "{name}"' if ln.startswith("name =") else ln for ln in text.splitlines()]
        spec = tmp_path / "s.toml"
        spec.write_text("\n".join(lines) + "\n")
        out = tmp_path / "a" / "b" / "R"
        assert main(["run", str(spec), "--out", str(out), "--no-figures"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.count("\n") == 0 and "cannot be a file name" in err and repr(name) in err
        assert not out.exists() and not (tmp_path / "escaped.mcap").exists()
    assert victim.read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["s.toml", "victim"]


def test_a_campaign_name_with_a_separator_is_refused() -> None:
    from fdi.campaign.spec import CampaignSpec

    with pytest.raises(ConfigError, match="'..'"):
        CampaignSpec(name="../up", scenario="arm2dof-ideal")


# -- whole or not at all ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("code", "cause"),
    [
        (errno.ENOSPC, "no space left"),
        (errno.EROFS, "read-only"),
        (errno.EFBIG, "file too large"),
    ],
)
def test_a_fault_in_the_replace_keeps_the_old_model_and_is_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, code: int, cause: str
) -> None:
    path = _model(coulomb=2.0).save(tmp_path / "m.toml")
    old = path.read_bytes()

    def fail(src: object, dst: object) -> None:
        raise OSError(code, os.strerror(code), str(dst))

    monkeypatch.setattr(os, "replace", fail)
    with pytest.raises(OutputError) as info:
        _model(coulomb=3.0).save(path)
    monkeypatch.undo()
    text = str(info.value)
    assert text.startswith(f"{path}: cannot write: ") and cause in text and "\n" not in text
    assert info.value.errno == code and isinstance(info.value, FdiError | OSError)
    assert path.read_bytes() == old and IdentifiedModel.load(path).coulomb == (2.0, 0.0)
    assert _leftovers(tmp_path) == []


def test_a_file_size_limit_in_a_real_process_keeps_the_old_model(tmp_path: Path) -> None:
    path = _model(coulomb=2.0).save(tmp_path / "m.toml")
    old = path.read_bytes()
    assert len(old) > 512
    script = textwrap.dedent(
        f"""
        import resource, sys
        sys.path[:0] = [{str(Path(__file__).parent)!r}, {str(Path(__file__).parents[1])!r}]
        from test_output import _model
        from fdi.errors import OutputError
        resource.setrlimit(resource.RLIMIT_FSIZE, (256, 256))  # as `ulimit -f`, in bytes
        try:
            _model(coulomb=3.0).save({str(path)!r})
        except OutputError as e:
            print(e)
            sys.exit(2)
        """
    )
    done = subprocess.run(
        [sys.executable, "-c", script],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=Path(fdi.__file__).parents[1],  # this checkout's fdi
    )
    assert done.returncode == 2, done.stderr
    assert done.stdout.strip() == f"{path}: cannot write: " + _output._CAUSES[errno.EFBIG]
    assert path.read_bytes() == old and IdentifiedModel.load(path).coulomb == (2.0, 0.0)
    assert _leftovers(tmp_path) == []


def test_a_run_log_on_a_full_disk_is_one_line_and_leaves_nothing(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    t = np.arange(20_000) * 1e-3
    run = make_run(t, name="big", q_meas=rng.normal(size=(t.size, 2)))
    with tmpfs(tmp_path / "disk", "64k") as disk:
        with pytest.raises(OutputError) as info:
            fdi.write_run(run, disk)
        assert str(info.value) == f"{disk / 'big.mcap'}: cannot write: no space left on the device"
        assert list(disk.iterdir()) == []


def test_a_read_only_folder_fails_fdi_run_before_the_work(tmp_path: Path, capsys) -> None:
    with tmpfs(tmp_path / "ro", "64k", read_only=True) as ro:
        code = main(["run", "arm2dof-ideal", "--out", str(ro / "R"), "--no-figures"])
        err = capsys.readouterr()
    assert code == 2 and err.out == ""
    assert err.err.strip() == f"fdi: error: {ro}: cannot write into the folder: " + (
        "the file system is read-only"
    )


def test_an_output_folder_that_is_a_file_is_one_line(tmp_path: Path, capsys) -> None:
    (tmp_path / "R").write_text("")
    assert main(["run", "arm2dof-ideal", "--out", str(tmp_path / "R"), "--no-figures"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == f"fdi: error: {tmp_path / 'R'}: cannot write into it: it is a file, not a folder"


def test_a_model_path_that_is_a_folder_is_refused_before_identifying(
    tmp_path: Path, capsys
) -> None:
    (tmp_path / "m.toml").mkdir()
    missing = tmp_path / "no-such-run.mcap"  # never read: the output is checked first
    code = main(["identify", str(missing), "--robot", "arm2dof", "--out", str(tmp_path / "m.toml")])
    assert code == 2
    assert capsys.readouterr().err.strip() == (
        f"fdi: error: {tmp_path / 'm.toml'}: cannot write: is a folder, not a file"
    )


def test_replacing_yields_a_path_beside_the_target_and_removes_it_on_error(
    tmp_path: Path,
) -> None:
    target = tmp_path / "fig.svg"
    target.write_text("old")
    with pytest.raises(KeyboardInterrupt), _output.replacing(target) as tmp:
        assert tmp.parent == tmp_path and tmp.name.endswith(_output.PARTIAL)
        tmp.write_text("half")
        raise KeyboardInterrupt
    assert target.read_text() == "old" and _leftovers(tmp_path) == []
    with _output.replacing(target) as tmp:
        tmp.write_text("new")
    assert target.read_text() == "new" and _leftovers(tmp_path) == []


@pytest.mark.slow
def test_fdi_identify_under_a_file_size_limit_keeps_the_old_model(tmp_path: Path) -> None:
    import resource

    base = Scenario.load("arm2dof-ideal")
    scenario = base.replace(name="fit", duration=0.5)
    log = fdi.simulate(scenario, log_dir=tmp_path, cache=False).path
    old = _model(coulomb=2.0).save(tmp_path / "m.toml").read_bytes()

    def limit() -> None:  # in the child, as `ulimit -f` does
        resource.setrlimit(resource.RLIMIT_FSIZE, (256, 256))

    done = subprocess.run(
        [sys.executable, "-m", "fdi.cli", "identify", str(log), "--robot", "arm2dof"]
        + ["--out", str(tmp_path / "m.toml")],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
        preexec_fn=limit,
        cwd=Path(fdi.__file__).parents[1],
    )
    *warned, last = done.stderr.splitlines()  # a 0.5 s run: a weak-data warning first
    assert done.returncode == 2 and all(w.startswith("fdi: warning: ") for w in warned)
    cause = _output._CAUSES[errno.EFBIG]
    assert last == f"fdi: error: {tmp_path / 'm.toml'}: cannot write: {cause}"
    assert (tmp_path / "m.toml").read_bytes() == old and _leftovers(tmp_path) == []
