"""A fault type registered from the test suite goes through the whole package.

The toy kind (``toy_fault.py``: one family, one entry) is parsed, validated,
sized, planned by a campaign grid, injected in a real simulation, labelled with
its pinned code, logged, decoded back from the log's own code table and listed
by ``fdi faults``; once unregistered, nothing sees it.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import toy_fault

import fdi
from fdi.campaign import load_campaign, make_plan
from fdi.cli import main
from fdi.errors import ConfigError
from fdi.faults import (
    FAULTS,
    check_fault_kind,
    decode_labels,
    fault_codes,
    parse_fault,
)
from fdi.faults.sizing import fault_size
from fdi.faults.spec import fault_kind, fault_types
from fdi.io import load_run, write_run

CAMPAIGN = """
name = "toy"
scenario = "arm2dof-nominal"
duration = 0.6
seed = 5

[diagnosis]
enabled = false

[faults]
types = ["torque_doubling"]
joints = [2]
sizes = [0.05]
onset = [0.2, 0.2]
onsets = 1
duration = 0.2

[nominal]
runs = 0
"""


def test_a_registered_toy_kind_is_parsed_sized_planned_run_logged_and_listed(tmp_path, capsys):
    arm = fdi.Robot.load("arm2dof")
    with FAULTS.registered(toy_fault.KIND) as kind:
        assert kind is toy_fault.KIND and FAULTS.get("torque_doubling") is kind
        ft = "torque_doubling"
        assert fault_kind(ft).code == toy_fault.CODE and fault_types()[-1] == ft
        spec = parse_fault("torque_doubling:joint=2,t=0.2,duration=0.2,size=3")
        assert (spec.type, spec.joint, spec.size, spec.code) == (ft, 2, 3.0, 100)
        with pytest.raises(ConfigError) as err:
            parse_fault("torque_doubling:joint=2,t=0.2,duration=0.2,size=3,frequency=2")
        assert err.value.key == "frequency"
        assert "valid keys: type, t, joint, size, duration" in str(err.value)
        with pytest.raises(ConfigError, match="needs duration"):
            fdi.FaultSpec(ft, t=0.2, joint=2, size=3.0)
        assert fault_size("torque_doubling", 0.05, arm, 2) == pytest.approx(0.05 * 90.59)

        path = tmp_path / "toy.toml"
        path.write_text(CAMPAIGN)
        (planned,) = make_plan(load_campaign(path)).runs
        assert planned.run_id == "00000-torque_doubling-j2-5pct"
        assert planned.facts["fault"]["code"] == 100
        assert planned.facts["fault"]["size"] == pytest.approx(4.5295)

        # on the ideal arm: no drive delay or filter between the command and the fault
        (run,) = fdi.simulate([planned.scenario.ideal()])
        k0, mid, k1 = 200, 300, 400  # steps of t = 0.2, 0.3, 0.4 s at dt = 1 ms
        added = run.tau_applied - run.tau_cmd
        assert np.abs(added[:k0]).max() == 0.0 and np.abs(added[k1:]).max() == 0.0
        assert np.allclose(added[k0:mid, 1], 4.5295, rtol=0, atol=1e-9)
        assert np.allclose(added[mid:k1, 1], 2 * 4.5295, rtol=0, atol=1e-9)
        assert np.all(added[:, 0] == 0.0)
        assert set(np.unique(run.labels[k0:k1, 1]).tolist()) == {100}
        assert np.count_nonzero(run.labels) == k1 - k0
        assert run.metadata["fault_codes"]["torque_doubling"] == 100

        log = write_run(run, tmp_path / "toy.mcap")
        main(["faults", "--json"])
        listing = json.loads(capsys.readouterr().out)
        assert listing["torque_doubling"].startswith("actuator; code 100; keys type, t [s]")
        check_fault_kind(toy_fault.KIND, arm)

    # gone once the block ends; the log still decodes with its own code table
    with pytest.raises(ValueError, match="unknown fault type 'torque_doubling'"):
        fault_kind("torque_doubling")
    with pytest.raises(ConfigError, match="unknown fault type 'torque_doubling'"):
        parse_fault("torque_doubling:joint=2,t=0.2,duration=0.2,size=3")
    assert "torque_doubling" not in fault_codes()
    main(["faults", "--json"])
    assert "torque_doubling" not in json.loads(capsys.readouterr().out)
    back = load_run(log)
    assert back.metadata["fault_codes"]["torque_doubling"] == 100
    names = decode_labels(back)
    assert set(names[k0:k1, 1].tolist()) == {"torque_doubling"}
    assert set(names[:k0].ravel().tolist()) == {"healthy"}
    with pytest.raises(ValueError, match="label code 100.0 is not in the run's table"):
        decode_labels(back.labels, fault_codes())  # today's registry no longer holds it
