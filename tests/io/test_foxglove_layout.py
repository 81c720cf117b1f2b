"""The shipped Foxglove layout points at topics and fields that a run log has."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from mcap.reader import make_reader

import fdi
from fdi.io import load_run

LAYOUT = Path(__file__).resolve().parents[2] / "foxglove" / "arm2dof-diagnosis.json"


def _paths(layout: dict) -> list[str]:
    out = []
    for cfg in layout["configById"].values():
        for p in cfg.get("paths", []):
            out.append(p["value"])
        if "topicPath" in cfg:
            out.append(cfg["topicPath"])
        for topic in cfg.get("topics", {}):
            out.append(topic)
    return out


def _panels(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels(node["first"]) + _panels(node["second"])


@pytest.fixture(scope="module")
def log(tmp_path_factory) -> Path:
    scenario = (
        fdi.Scenario.load("arm2dof-nominal")
        .ideal()
        .replace(duration=0.2, faults=(fdi.parse_fault("actuator_bias:t=0.1,size=0.05,joint=1"),))
    )
    return fdi.simulate(scenario, log_dir=tmp_path_factory.mktemp("layout")).path


def test_every_panel_is_placed_and_every_path_resolves_in_a_log(log):
    layout = json.loads(LAYOUT.read_text())
    assert sorted(_panels(layout["layout"])) == sorted(layout["configById"])
    with open(log, "rb") as f:
        summary = make_reader(f).get_summary()
    topics = {c.topic for c in summary.channels.values()}
    run = load_run(log)
    fields = {
        "/residual/momentum": {"residual": run.residual},
        "/observer/kalman": {"d_hat": run.d_hat, "nis": run.nis},
        "/tracking_error": {"joint": run.q_ref - run.q},
        "/faults/labels": {"code": run.labels},
    }
    for path in _paths(layout):
        m = re.fullmatch(r"(/[\w/]+?)(?:\.(\w+)(?:\[(\d+)\])?)?", path)
        assert m, path
        topic, field, index = m.groups()
        assert topic in topics, path
        if field is not None:
            series = fields[topic][field]
            assert series is not None, path
            if index is not None:
                assert int(index) < series.shape[1], path
