"""One registry API for detectors, observers and fault kinds, and the refusal of bad plugins."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from toy_plugins import LOWPASS

import fdi
from fdi.errors import ConfigError, PluginError
from fdi.faults.spec import fault_kind, fault_types
from fdi.plugins import GROUPS, Registry, load_plugins, registry
from fdi.records import DIAGNOSIS_CHANNELS


class AbsAbove(fdi.Detector):
    """|z| above h."""

    name = "abs_above"

    def __init__(self, threshold: float = math.inf) -> None:
        self.threshold = threshold

    def fit(self, z, dt, false_alarms_per_hour):
        return self

    def update(self, z):
        return np.abs(z)


def _fault_kind() -> Any:
    return dataclasses.replace(fdi.FAULTS.get("actuator_bias"), name="toy_kind", code=120)


#: Per family: its registry, a new entry and its name, a shipped name.
FAMILIES: dict[str, tuple[Callable[[], Registry[Any]], Callable[[], Any], str, str]] = {
    "detector": (lambda: fdi.DETECTORS, lambda: AbsAbove, "abs_above", "cusum"),
    "observer": (lambda: fdi.OBSERVERS, lambda: LOWPASS, "lowpass", "momentum"),
    "fault kind": (lambda: fdi.FAULTS, _fault_kind, "toy_kind", "actuator_bias"),
}


def _shipped_clash(family: str, entry: Any, shipped: str) -> Any:
    """``entry`` under the name of a shipped entry."""
    if family == "detector":
        return type("Cusum", (AbsAbove,), {"name": shipped, "__module__": __name__})
    if family == "observer":
        return dataclasses.replace(entry, name=shipped)
    return dataclasses.replace(entry, name=shipped, code=121)


@pytest.mark.parametrize("family", FAMILIES)
def test_the_registry_verbs_behave_the_same_for_every_family(family):
    get_registry, make, name, shipped = FAMILIES[family]
    reg = get_registry()
    assert reg.family == family and reg.group in GROUPS and registry(reg.group) is reg
    before = reg.names()
    assert shipped in reg.shipped and shipped in before and name not in reg
    entry = reg.register(make())
    try:
        assert reg.get(name) is entry and reg.names() == (*before, name) and name in reg
        assert reg.entries()[-1] is entry and reg.by_name[name] is entry
        with pytest.raises(PluginError, match=f"{family} '{name}'.*name: is registered already"):
            reg.register(make())
    finally:
        assert reg.unregister(name) is entry
    assert reg.names() == before
    with pytest.raises(ConfigError, match=f"unknown {family} '{name}'; valid: '{before[0]}'"):
        reg.get(name)
    with pytest.raises(ConfigError, match=f"no {family} '{name}' is registered"):
        reg.unregister(name)
    with pytest.raises(RuntimeError, match="inside"):  # removed on leaving, even on an error
        with reg.registered(make()) as inside:
            assert reg.get(name) is inside
            raise RuntimeError("inside")
    assert reg.names() == before
    with pytest.raises(PluginError, match=f"name: is taken by a shipped {family}; choose another"):
        reg.register(_shipped_clash(family, make(), shipped))
    assert reg.names() == before and reg.get(shipped) is not None


def test_registering_an_observer_declares_its_log_channel_and_removing_withdraws_it():
    topic = LOWPASS.channel.topic
    assert topic not in DIAGNOSIS_CHANNELS
    with fdi.OBSERVERS.registered(LOWPASS):
        assert DIAGNOSIS_CHANNELS[topic] is LOWPASS.channel
    assert topic not in DIAGNOSIS_CHANNELS


def test_a_registered_fault_kind_is_a_fault_type_until_removed():
    with fdi.FAULTS.registered(_fault_kind()):
        assert fault_kind("toy_kind").code == 120 and "toy_kind" in fault_types()
        assert fdi.FaultSpec("toy_kind", t=0.0, joint=1, size=1.0).type == "toy_kind"
    assert "toy_kind" not in fault_types()
    with pytest.raises(ValueError, match="unknown fault type 'toy_kind'"):
        fault_kind("toy_kind")


class NoUpdate(fdi.Detector):
    def fit(self, z, dt, false_alarms_per_hour):
        return self


class UpdateWithoutSample(AbsAbove):
    name = "no_sample"

    def update(self):  # type: ignore[override]
        return None


class FitWithoutRate(AbsAbove):
    name = "fit_two"

    def fit(self, z, dt):  # type: ignore[override]
        return self


class NeedsArgument(AbsAbove):
    name = "needs_argument"

    def __init__(self, threshold: float) -> None:
        self.threshold = threshold


class HidesParameter(AbsAbove):
    name = "hides"

    def __init__(self, threshold: float = math.inf, margin: float = 1.0) -> None:
        self.threshold = threshold


class ShippedName(AbsAbove):
    name = "cusum"


def _where(cls: type) -> str:
    return f"detector {__name__}.{cls.__qualname__}"


@pytest.mark.parametrize(
    "cls, message",
    [
        (NoUpdate, "{where}: does not define update (see fdi.Detector)"),
        (
            UpdateWithoutSample,
            "{where}: update(self) cannot be called as update(self, z)",
        ),
        (
            FitWithoutRate,
            "{where}: fit(self, z, dt) cannot be called as fit(self, z, dt, false_alarms_per_hour)",
        ),
        (
            NeedsArgument,
            "{where}: cannot be made without arguments (TypeError: NeedsArgument.__init__() "
            "missing 1 required positional argument: 'threshold'); every __init__ parameter "
            "needs a default",
        ),
        (HidesParameter, "{where}: keeps no attribute 'margin' for its parameter 'margin'"),
        (
            ShippedName,
            "detector 'cusum' ({mod}.ShippedName): name: is taken by a shipped detector; "
            "choose another than threshold, cusum, glr, chi2",
        ),
        (
            dataclasses.dataclass(frozen=True)(type("PeakConfig", (), {"__module__": __name__})),
            "{where}: names a class that is neither a subclass of fdi.Detector nor a DetectorEntry",
        ),
    ],
    ids=lambda x: x.__name__ if isinstance(x, type) else "",
)
def test_a_bad_detector_class_is_a_plugin_error_naming_it(cls, message):
    names = fdi.DETECTORS.names()
    with pytest.raises(PluginError) as err:
        fdi.DETECTORS.register(cls)
    assert str(err.value) == message.format(where=_where(cls), mod=__name__)
    assert fdi.DETECTORS.names() == names


def test_a_fit_that_returns_something_else_is_refused_when_fitted():
    class Other(AbsAbove):
        name = "other"

        def fit(self, z, dt, false_alarms_per_hour):
            return 1.0

    x = np.random.default_rng(1).normal(size=(200, 1))
    with pytest.raises(PluginError, match="detector 'other': fit must return self, got 1.0"):
        fdi.detect.calibrate(x, Other())


def test_load_plugins_is_done_once_per_group():
    first = load_plugins()
    assert set(first) == set(GROUPS)
    assert load_plugins() == {group: () for group in GROUPS}
