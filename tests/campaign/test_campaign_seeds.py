"""Every run of a campaign has its own noise seed, stable across reruns, on one physical arm."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np
import pytest

from fdi.campaign import load_campaign, make_plan
from fdi.campaign.seeds import SeedBook, run_seed, run_seeds

SPEC = """
name = "seeds"
scenario = "arm2dof-nominal"
duration = 0.3
seed = 5
controllers = ["fuzzy_pid", "pid"]

[diagnosis]
enabled = false

[faults]
types = ["actuator_bias", "sensor_bias"]
joints = [1, 2]
sizes = [0.02, 0.02, 0.2]
sensor_unit = "grid"
onset = [0.1, 0.2]
onsets = 2
repeats = 3

[nominal]
runs = 4
"""


pytestmark = pytest.mark.filterwarnings("ignore:.*sensor fault.*above:UserWarning")


def _plan(tmp_path: Path, text: str = SPEC):
    path = tmp_path / "seeds.toml"
    path.write_text(text)
    return make_plan(load_campaign(path))


def test_no_two_runs_share_a_seed_and_a_rerun_gives_the_same(tmp_path) -> None:
    plan = _plan(tmp_path)
    # 2 controllers x (4 nominal + 2 types x 2 joints x 3 sizes x 2 onsets x 3 repeats)
    assert len(plan) == 2 * (4 + 2 * 2 * 3 * 2 * 3)
    seeds = [r.scenario.seed for r in plan]
    assert len(set(seeds)) == len(seeds)  # the grid's repeated size 0.02 included
    assert [r.facts["seed"] for r in plan] == seeds
    again = _plan(tmp_path)
    assert [r.scenario.seed for r in again] == seeds
    # one physical arm: the pinned mismatch seed is the same for every run
    assert len({r.scenario.plant.mismatch.seed for r in plan}) == 1
    assert plan.runs[0].scenario.plant.mismatch.seed is not None


def test_a_runs_seed_depends_on_its_identity_not_its_place(tmp_path) -> None:
    plan = _plan(tmp_path)
    fewer = _plan(tmp_path, SPEC.replace('["actuator_bias", "sensor_bias"]', '["sensor_bias"]'))
    kept = [r for r in fewer if r.facts["label"] == "sensor_bias"]
    full = [r for r in plan if r.facts["label"] == "sensor_bias"]
    assert kept[0].run_id != full[0].run_id  # the runs moved in the plan ...
    assert [r.scenario.seed for r in kept] == [r.scenario.seed for r in full]  # ... seeds stayed


def test_the_seed_is_the_documented_derivation() -> None:
    identity = "fuzzy_pid|nominal||0|0"
    words = np.frombuffer(hashlib.sha256(identity.encode()).digest(), dtype="<u4").tolist()
    want = int(np.random.SeedSequence([5, *words]).generate_state(1, np.uint64)[0]) >> 1
    assert run_seed(5, identity) == want == 6709805468694129563  # pinned: seeds are stable
    assert 0 <= want < 2**63
    book = SeedBook(5)
    first, second = (run_seed(5, book.identity("pid", "fault", "x", 0)) for _ in range(2))
    assert first == run_seed(5, "pid|fault|x|0|0") and second == run_seed(5, "pid|fault|x|0|1")
    assert first != second
    assert run_seed(6, identity) != want


@pytest.mark.parametrize("campaign_seed", [0, 5, 2**32 - 1, 2**32, 2**62 + 3])
def test_the_seeds_made_at_once_are_numpys_seed_sequence_seeds(campaign_seed: int) -> None:
    ids = [
        f"fuzzy_pid|fault|actuator_bias:joint={j},t=1,size={j / 7:g}|{j % 3}|0" for j in range(64)
    ]
    assert run_seeds(campaign_seed, ids) == [run_seed(campaign_seed, i) for i in ids]
    assert run_seeds(campaign_seed, []) == []
    with pytest.raises(ValueError, match="campaign seed"):
        run_seeds(-1, ids)
