"""``fdi dataset report`` and ``fdi campaign run --report`` from the command line."""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path

import pytest

from fdi.cli import main

SPEC = """
name = "report-cli"
scenario = "arm2dof-ideal"
duration = 0.8
seed = 2

[faults]
types = ["actuator_bias"]
joints = [2]
sizes = [0.2]
onset = [0.4, 0.4]
duration = 0.2

[nominal]
runs = 1

[diagnosis]
calibration_runs = 1
"""


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    root = tmp_path_factory.mktemp("cli")
    spec = root / "spec.toml"
    spec.write_text(SPEC)
    out = root / "ds"
    args = ["campaign", "run", str(spec), "--out", str(out), "--workers", "1"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main([*args, "--report", "--json"]) == 0
    return out, json.loads(buf.getvalue())


def test_campaign_run_report_writes_it_into_the_dataset(made) -> None:
    out, result = made
    assert result["report"] == str(out / "report" / "index.html")
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert (summary["runs"], summary["fault_free_runs"]) == (2, 1)


def test_dataset_report_prints_where_the_report_is(made, tmp_path, capsys) -> None:
    out, _ = made
    target = tmp_path / "rep"
    args = ["dataset", "report", str(out), "--out", str(target), "--quiet", "--factors", "1"]
    assert main(args) == 0
    assert capsys.readouterr().out == f"report: {target / 'index.html'}\n"
    summary = json.loads((target / "summary.json").read_text())
    assert summary["factors"] == [1.0] and summary["runs"] == 2
    assert (target / "roc.csv").is_file() and (target / "detection.png").is_file()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["nosuch"], "nosuch: no such dataset folder"),
        (["."], "not a dataset folder (no runs/ inside)"),
        ([".", "--factors", "1,x"], "--factors: expected numbers separated by commas"),
    ],
)
def test_bad_input_is_one_line_naming_it(args, message, tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["dataset", "report", *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith("fdi: error: ") and message in err and err.count("\n") == 1
