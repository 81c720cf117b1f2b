"""What the runs of a batch share is built once: the fit look-up and the scenario table."""

from __future__ import annotations

import dataclasses

import fdi
import fdi.sim.fit
from fdi.control import SignalSource
from fdi.scenario import Scenario
from fdi.sim.sections import SectionsKey


def _base() -> Scenario:
    base = Scenario.load("paper-feasible").ideal().replace(duration=0.1, disturbances=())
    controller = dataclasses.replace(base.controller, error_rate=SignalSource.MEASURED)
    diagnosis = dataclasses.replace(base.diagnosis, enabled=False)
    return base.replace(controller=controller, diagnosis=diagnosis)


def test_a_key_compares_the_identities_of_the_fields_it_keeps() -> None:
    s = _base()
    skip = frozenset({"name", "seed"})
    assert SectionsKey(s, skip) == SectionsKey(s.replace(name="b", seed=7), skip)
    assert hash(SectionsKey(s, skip)) == hash(SectionsKey(s.replace(seed=7), skip))
    # an equal controller that is another object is another key: a miss, never a wrong hit
    other = s.replace(controller=dataclasses.replace(s.controller))
    assert other.controller == s.controller and SectionsKey(other, skip) != SectionsKey(s, skip)
    assert SectionsKey(s, skip) != SectionsKey(s.replace(duration=0.2), skip)
    assert SectionsKey(s, frozenset({"name"})) != SectionsKey(
        s.replace(seed=7), frozenset({"name"})
    )
    assert SectionsKey(s, skip) != s


def test_each_run_records_its_own_scenario_table(tmp_path) -> None:
    base = _base()
    scenarios = [base.replace(name=f"run{i}", seed=10 + i) for i in range(3)]
    scenarios.append(base.replace(name="long", seed=3, duration=0.2))
    runs = fdi.simulate(scenarios, log_dir=tmp_path)
    for s, r in zip(scenarios, runs, strict=True):
        assert r.metadata["scenario"] == s.to_dict()
        assert list(r.metadata["scenario"]) == list(s.to_dict())  # the keys in their order
    assert runs[3].metadata["scenario"]["duration"] == 0.2
    runs[0].metadata["scenario"]["trajectory"]["kind"] = "changed"  # a table of its own
    assert runs[1].metadata["scenario"] == scenarios[1].to_dict()
    assert fdi.load_run(runs[2].path).metadata["scenario"] == scenarios[2].to_dict()


def test_copies_that_differ_in_name_seed_or_faults_look_their_fit_up_once(monkeypatch) -> None:
    calls = []
    record = fdi.sim.fit.fit_record

    def counted(scenario: Scenario) -> dict:
        calls.append(scenario.name)
        return record(scenario)

    monkeypatch.setattr(fdi.sim.fit, "fit_record", counted)
    base = _base()
    fault = fdi.faults.parse_fault("actuator_bias:joint=1,t=0.05,size=1", key="f", source="t")
    copies = [base.replace(name=f"run{i}", seed=i) for i in range(3)]
    copies.append(base.replace(name="faulty", faults=(fault,)))
    copies.append(base.replace(name="slow", duration=0.2))  # another time grid: its own record
    fitter = fdi.sim.fit.Fitter(cache=False)
    fits = [fitter(s) for s in copies]
    assert calls == ["run0", "slow"]
    assert all(f is fits[0] for f in fits[:4])
    assert fits[4].fingerprint != fits[0].fingerprint
