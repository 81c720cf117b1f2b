"""The fault-kind table: pinned label codes, the registry's rules, and every kind's conformance."""

from __future__ import annotations

import dataclasses
import json
from typing import ClassVar

import numpy as np
import pytest

import fdi
from fdi.cli import main
from fdi.errors import ConfigError
from fdi.faults import (
    FAULTS,
    HEALTHY,
    LABEL_DTYPE,
    FaultClass,
    FaultKey,
    FaultKind,
    FaultSpec,
    FaultType,
    Stage,
    check_fault_kind,
    decode_labels,
    fault_codes,
    fault_kind,
    fault_kinds,
    fault_type_of_code,
    fault_types,
)
from fdi.faults.table import SHIPPED
from fdi.io import load_run, write_run

#: The label codes stored in every dataset: they must never change.
PINNED = {
    "actuator_bias": 1,
    "loss_of_effectiveness": 2,
    "actuator_stuck": 3,
    "actuator_saturation": 4,
    "sensor_bias": 5,
    "sensor_drift": 6,
    "sensor_freeze": 7,
    "sensor_noise": 8,
    "sensor_dropout": 9,
    "sensor_gain": 10,
    "external_impulse": 11,
    "external_step": 12,
    "external_sine": 13,
    "collision": 14,
    "payload": 15,
    "friction": 16,
}


def test_the_label_codes_are_pinned_unique_and_leave_0_to_healthy():
    assert fault_codes() == PINNED
    assert {k.name: k.code for k in SHIPPED} == PINNED
    codes = [k.code for k in fault_kinds()]
    assert len(set(codes)) == len(codes) and HEALTHY == 0 and 0 not in codes
    assert max(codes) <= np.iinfo(LABEL_DTYPE).max
    assert all(fault_kind(n).code == c and fault_type_of_code(c) == n for n, c in PINNED.items())


def test_the_class_of_each_kind_is_the_one_fdi_faults_prints(capsys):
    main(["faults", "--json"])
    listing = json.loads(capsys.readouterr().out)
    assert list(listing) == list(PINNED)
    for kind in fault_kinds():
        cls, code = listing[kind.name].split("; ")[:2]
        assert (cls, code) == (kind.fault_class.value, f"code {kind.code}")
    main(["faults"])
    text = capsys.readouterr().out.splitlines()
    assert text[13].split()[:4] == ["collision", "external;", "code", "14;"]


@pytest.mark.parametrize("kind", SHIPPED, ids=lambda k: k.name)
def test_every_shipped_kind_passes_the_conformance_check(kind, arm2dof):
    check_fault_kind(kind, arm2dof)


# -- the checker finds broken kinds ------------------------------------------------------------


class _Late:
    """An actuator offset applied one step after its window: the label and effect disagree."""

    STAGE: ClassVar[Stage] = Stage.ACTUATOR

    def __init__(self, items, ctx):
        self.items = items

    def reset(self) -> None:
        pass

    def enter(self, on):
        pass

    def apply(self, tau, k):
        it = self.items
        late = (it.k0 < k) & (k <= it.k1)
        np.add.at(tau, (it.row[late], it.joint[late]), it.size[late])


class _Unseeded(_Late):
    """A noisy offset drawn from a generator that ignores every seed."""

    def apply(self, tau, k):
        it = self.items
        on = (it.k0 <= k) & (k < it.k1)
        np.add.at(tau, (it.row[on], it.joint[on]), np.random.default_rng().normal(size=on.sum()))


class _BatchLeak(_Late):
    """An offset that grows with the number of rows in the batch."""

    def apply(self, tau, k):
        it = self.items
        on = (it.k0 <= k) & (k < it.k1)
        np.add.at(tau, (it.row[on], it.joint[on]), it.size[on] * tau.shape[0])


def _broken(family: type, name: str) -> FaultKind:
    bias = fault_kind("actuator_bias")
    return dataclasses.replace(bias, name=name, code=120, family=family)


@pytest.mark.parametrize(
    "family, check",
    [(_Late, "window"), (_Unseeded, "determinism"), (_BatchLeak, "batch_invariance")],
)
def test_the_check_names_what_a_broken_kind_gets_wrong(family, check, arm2dof):
    with FAULTS.registered(_broken(family, "broken")):
        with pytest.raises(ConfigError) as err:
            check_fault_kind("broken", arm2dof)
    assert err.value.key == check
    assert "fault kind 'broken'" in str(err.value)


# -- the registry ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "change, key, match",
    [
        ({"name": "actuator_bias"}, "name", "taken by a shipped fault kind"),
        ({"name": "Bad Name"}, "name", "lower-case name"),
        ({"code": 5}, "code", r"code 5 is taken by sensor_bias; .* \(the lowest is 17\)"),
        ({"code": 0}, "code", r"must be in 1\.\.127 \(0 is healthy\)"),
        ({"code": 200}, "code", r"must be in 1\.\.127"),
        ({"keys": (FaultKey("gain", "", "x"),)}, "keys", "key 'gain' is not a fault key"),
        ({"family": object}, "family", "has no STAGE"),
        ({"target": "wrist"}, "target", "unknown target 'wrist'; valid: joint, link, tool"),
    ],
)
def test_registration_refuses_a_bad_entry_naming_its_field(change, key, match):
    entry = dataclasses.replace(fault_kind("actuator_bias"), name="new_kind", code=121)
    entry = dataclasses.replace(entry, **change)
    with pytest.raises(ConfigError, match=match) as err:
        FAULTS.register(entry)
    assert err.value.key == key
    assert fault_codes() == PINNED


def test_unregistering_removes_a_kind_and_its_member():
    entry = dataclasses.replace(fault_kind("actuator_bias"), name="temporary", code=122)
    assert FAULTS.register(entry) is entry
    assert fault_kind("temporary") is entry and fault_types()[-1] == "temporary"
    assert len(fault_types()) == 17
    assert FAULTS.unregister("temporary") is entry
    assert "temporary" not in fault_types() and len(fault_types()) == 16
    with pytest.raises(ValueError, match="unknown fault type 'temporary'"):
        fault_kind("temporary")
    with pytest.raises(ConfigError, match="no fault kind 'temporary' is registered"):
        FAULTS.unregister("temporary")
    with pytest.raises(ConfigError):  # the context manager unregisters on an error too
        with FAULTS.registered(entry):
            raise ConfigError("inside")
    assert "temporary" not in fault_codes()


def test_fault_types_are_the_names_of_the_kinds_with_constants_for_the_shipped_ones():
    constants = {k: v for k, v in vars(FaultType).items() if k.isupper()}
    assert constants == {n.upper(): n for n in PINNED}
    assert fault_types() == tuple(PINNED) and all(type(t) is str for t in fault_types())
    spec = FaultSpec(FaultType.SENSOR_BIAS, t=0.0, joint=1, size=0.1)
    assert spec.type == "sensor_bias" and spec.to_dict()["type"] == "sensor_bias"
    assert spec.kind is fault_kind("sensor_bias") and spec.fault_class is FaultClass.SENSOR
    with pytest.raises(ValueError, match="unknown fault type 'shock'; valid: actuator_bias, "):
        fault_kind("shock")


# -- labels decode from the log's own table ----------------------------------------------------


def test_a_logged_run_decodes_its_labels_from_its_own_metadata(tmp_path):
    base = fdi.Scenario.load("arm2dof-nominal").replace(duration=0.4)
    base = base.replace(diagnosis=dataclasses.replace(base.diagnosis, enabled=False))
    faults = (
        fdi.parse_fault("sensor_bias:joint=1,t=0.1,duration=0.1,size=0.01"),
        fdi.parse_fault("payload:t=0.3,size=2"),
    )
    (run,) = fdi.simulate([base.replace(name="codes", faults=faults)])
    back = load_run(write_run(run, tmp_path / "codes.mcap"))
    assert back.metadata["fault_codes"] == PINNED
    names = decode_labels(back)
    assert names.shape == run.labels.shape
    assert set(names[100:200, 0].tolist()) == {"sensor_bias"}
    assert set(names[300:].ravel().tolist()) == {"payload"}  # the tool's weight on both joints
    assert set(names[:100].ravel().tolist()) == {"healthy"}
    # a dataset written with another table decodes by its own, not by the registry's
    renumbered = {n: c + 50 for n, c in PINNED.items()}
    shifted = np.where(back.labels > 0, back.labels + 50, 0)
    assert np.array_equal(decode_labels(shifted, renumbered), names)
