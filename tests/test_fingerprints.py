"""Outputs of a fixed set of scenarios are bit for bit those recorded before the redesign.

The fingerprints in ``tests/data/fingerprints.json`` were recorded on the code as it
stood before the package was reorganised (see ``tests/fingerprint_cases.py``); every
array, event list and metrics dictionary of those runs must hash the same.
"""

from __future__ import annotations

import json

import pytest
from fingerprint_cases import DATA, cases, compute

RECORDED = json.loads(DATA.read_text())


@pytest.mark.parametrize("case", sorted(cases()))
def test_outputs_match_the_recorded_fingerprints(case: str) -> None:
    got = compute(case)
    want = RECORDED[case]
    assert sorted(got) == sorted(want)
    for run, fp in want.items():
        changed = sorted(k for k in set(fp) | set(got[run]) if fp.get(k) != got[run].get(k))
        assert not changed, f"{case}/{run}: {changed} differ from the recorded outputs"
