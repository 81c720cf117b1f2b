"""``[plant.mismatch]``: its keys and errors, the ideal arm, round trips, and the arm seed."""

from __future__ import annotations

import dataclasses
from typing import Any

import pytest

from fdi import Scenario
from fdi.errors import ConfigError
from fdi.mismatch import IDEAL, MismatchSpec, derived_seed
from fdi.sim.calibration import fingerprint

ARM: dict[str, Any] = {
    "seed": 11,
    "mass": 0.05,
    "com": 0.005,
    "inertia": 0.1,
    "viscous": [0.8, 0.3],
    "coulomb": [1.5, 0.5],
    "coulomb_velocity": 0.1,
    "tool_mass": 0.05,
    "actuator_delay": 2,
}


def _with(plant: dict) -> Scenario:
    data = Scenario.load("arm2dof-nominal").to_dict()
    data["plant"] = plant
    return Scenario.from_dict(data, source="test.toml")


def test_the_table_loads_and_round_trips() -> None:
    s = _with({"mismatch": ARM})
    m = s.plant.mismatch
    assert m == MismatchSpec(**{**ARM, "viscous": (0.8, 0.3), "coulomb": (1.5, 0.5)})
    assert not m.ideal
    assert Scenario.from_toml(s.to_toml()) == s
    assert Scenario.from_dict(s.to_dict()) == s
    assert s.to_dict()["plant"]["mismatch"]["viscous"] == [0.8, 0.3]


def test_ideal_by_default_and_by_name() -> None:
    assert _with({}).plant.mismatch is IDEAL
    named = _with({"mismatch": "ideal"})
    assert named.plant.mismatch == IDEAL and named.plant.mismatch.ideal
    assert Scenario.from_toml(named.to_toml()) == named
    shipped = Scenario.load("arm2dof-nominal")
    assert not shipped.plant.mismatch.ideal
    assert shipped.ideal().plant.mismatch.ideal
    assert shipped.ideal().plant.payload_kg == shipped.plant.payload_kg


@pytest.mark.parametrize(
    ("table", "key", "message"),
    [
        ({"mass": -0.1}, "plant.mismatch.mass", "must be a finite number >= 0"),
        ({"com": float("nan")}, "plant.mismatch.com", "finite"),
        ({"inertia": "10%"}, "plant.mismatch.inertia", "expected a number"),
        ({"viscous": [0.5, -1.0]}, "plant.mismatch.viscous[1]", "friction >= 0"),
        ({"coulomb_velocity": 0.0}, "plant.mismatch.coulomb_velocity", "> 0 rad/s"),
        ({"tool_mass": -1.0}, "plant.mismatch.tool_mass", ">= 0 kg"),
        ({"actuator_delay": 1.5}, "plant.mismatch.actuator_delay", "expected an integer"),
        ({"actuator_delay": -1}, "plant.mismatch.actuator_delay", "control periods"),
        ({"seed": -3}, "plant.mismatch.seed", ">= 0"),
        ({"friction": 1.0}, "plant.mismatch.friction", "unknown key 'friction'"),
    ],
)
def test_bad_values_name_their_key(table: dict, key: str, message: str) -> None:
    with pytest.raises(ConfigError, match=message) as e:
        _with({"mismatch": table})
    assert e.value.key == key
    assert e.value.source == "test.toml"


def test_only_ideal_names_an_arm() -> None:
    with pytest.raises(ConfigError, match="expected a table or 'ideal'") as e:
        _with({"mismatch": "real"})
    assert e.value.key == "plant.mismatch"


def test_a_per_joint_length_error_names_the_joint_count() -> None:
    import fdi

    s = _with({"mismatch": {"viscous": [1.0, 2.0, 3.0]}}).replace(duration=0.01)
    with pytest.raises(ConfigError, match="the robot has 2 joints, got 3 values") as e:
        fdi.simulate(s)
    assert e.value.key == "plant.mismatch.viscous"


def test_the_arm_seed_defaults_to_one_derived_from_the_scenario_seed() -> None:
    s = _with({"mismatch": {"mass": 0.05}})
    pinned = s.pin_arm()
    assert pinned.plant.mismatch.seed == derived_seed(s.seed) != s.seed
    assert derived_seed(s.seed) != derived_seed(s.seed + 1)
    # a copy with another noise seed made after pinning is the same physical arm
    assert pinned.replace(seed=99).pin_arm().plant.mismatch == pinned.plant.mismatch
    assert s.replace(seed=99).pin_arm().plant.mismatch != pinned.plant.mismatch
    # explicit seeds and the ideal arm are left alone
    explicit = _with({"mismatch": {"mass": 0.05, "seed": 4}})
    assert explicit.pin_arm() is explicit
    assert s.ideal().pin_arm().plant.mismatch is IDEAL


def test_the_calibration_fingerprint_tells_arms_apart() -> None:
    derived = _with({"mismatch": {"mass": 0.05}})
    # the fingerprint drops the noise seed, but a derived arm seed follows it
    assert fingerprint(derived) != fingerprint(derived.replace(seed=derived.seed + 1))
    assert fingerprint(derived) == fingerprint(derived.pin_arm())
    pinned = derived.pin_arm()
    assert fingerprint(pinned) == fingerprint(pinned.replace(seed=5))
    other = dataclasses.replace(pinned.plant.mismatch, seed=12345)
    assert fingerprint(pinned) != fingerprint(
        pinned.replace(plant=dataclasses.replace(pinned.plant, mismatch=other))
    )
    # the ideal arm: independent of the seed, and not the mismatched arm's
    ideal = derived.ideal()
    assert fingerprint(ideal) == fingerprint(ideal.replace(seed=3)) != fingerprint(pinned)


def test_a_campaign_runs_the_base_scenario_s_arm(tmp_path) -> None:  # noqa: ANN001
    from fdi.campaign.plan import make_plan
    from fdi.campaign.spec import load_campaign

    base = _with({"mismatch": {"mass": 0.05, "viscous": [1.0]}}).replace(duration=1.0)
    (tmp_path / "base.toml").write_text(base.to_toml())
    (tmp_path / "c.toml").write_text(
        'name = "c"\nscenario = "base.toml"\nseed = 3\n[nominal]\nruns = 3\n'
        '[faults]\ntypes = ["actuator_bias"]\nsizes = [0.05]\nonset = [0.5, 0.5]\n'
    )
    plan = make_plan(load_campaign(tmp_path / "c.toml"))
    arms = {r.scenario.plant.mismatch for r in plan}
    assert arms == {base.pin_arm().plant.mismatch}
    # 3 fault-free runs and 2 faulty ones (one per joint): one arm, five noise draws
    assert len(plan) == 5 and len({r.scenario.seed for r in plan}) == 5


def test_the_shipped_ideal_scenario_is_the_nominal_one_on_the_ideal_arm() -> None:
    ideal, nominal = Scenario.load("arm2dof-ideal"), Scenario.load("arm2dof-nominal")
    assert ideal.plant.mismatch is IDEAL
    # with the plain residual evaluation: the exact model has no model error to adapt to
    # or normalise, and validation checks the residual as the observer gives it
    exact = nominal.ideal()
    assert exact.diagnosis.adaptation.enabled  # Scenario.ideal() keeps the diagnosis
    exact = exact.replace(diagnosis=exact.diagnosis.plain())
    assert ideal == exact.replace(name=ideal.name, description=ideal.description)
