"""``fdi run --report``: the report of the runs it just wrote."""

from __future__ import annotations

import json

from fdi import _toml
from fdi.cli import main
from fdi.scenario import Scenario


def test_run_report_covers_the_runs_it_wrote(tmp_path, capsys) -> None:
    d = Scenario.load("arm2dof-ideal").to_dict()
    d.update(duration=0.8, name="short")
    d.pop("faults", None)
    spec = tmp_path / "short.toml"
    spec.write_text(_toml.dumps(d))
    out = tmp_path / "out"
    fault = "actuator_bias:joint=2,t=0.4,size=5"
    args = ["run", str(spec), "--out", str(out), "--no-figures", "--no-compare", "--fault", fault]
    assert main([*args, "--report", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["report"] == str(out / "report" / "index.html")
    summary = json.loads((out / "report" / "summary.json").read_text())
    assert summary["runs"] == len(result["runs"]) == 1 and summary["faults"] == 1
    # the one run has a fault: no fault-free time to count false alarms on
    assert "no fault-free run" in summary["not_computed"][0]
    assert main([*args, "--report"]) == 0
    assert f"report: {out / 'report' / 'index.html'}" in capsys.readouterr().out
