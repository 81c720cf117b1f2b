"""Outputs of a fixed set of scenarios are bit for bit those recorded before the redesign.

The fingerprints in ``tests/data/fingerprints.json`` were recorded on the code as it
stood before the package was reorganised (see ``tests/fingerprint_cases.py``); every
array, event list and metrics dictionary of those runs must hash the same. Each case runs
in a child process started with :data:`fingerprint_cases.REFERENCE_ENV` (numpy's
AVX-512 kernels off), so that the recorded hashes hold on any x86-64-v3 machine.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
from fingerprint_cases import DATA, REFERENCE_ENV, cases

RECORDED = json.loads(DATA.read_text())
SCRIPT = DATA.parent.parent / "fingerprint_cases.py"


def _compute_in_child(case: str) -> dict[str, dict[str, str]]:
    """Run name -> fingerprint of ``case``, computed by a child process."""
    done = subprocess.run(
        [sys.executable, str(SCRIPT), "--print", case],
        env=os.environ | REFERENCE_ENV,
        capture_output=True,
        text=True,
        check=False,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    result: dict[str, dict[str, str]] = json.loads(done.stdout.splitlines()[-1])
    return result


@pytest.mark.parametrize("case", sorted(cases()))
def test_outputs_match_the_recorded_fingerprints(case: str) -> None:
    got = _compute_in_child(case)
    want = RECORDED[case]
    assert sorted(got) == sorted(want)
    for run, fp in want.items():
        changed = sorted(k for k in set(fp) | set(got[run]) if fp.get(k) != got[run].get(k))
        assert not changed, f"{case}/{run}: {changed} differ from the recorded outputs"


def test_the_reference_environment_disables_numpys_avx512_kernels() -> None:
    """The child's numpy runs no AVX-512 kernel, whatever this machine has."""
    probe = (
        "from numpy._core import _multiarray_umath as m;"
        "print(sorted(k for k, on in m.__cpu_features__.items() if on))"
    )
    done = subprocess.run(
        [sys.executable, "-c", probe],
        env=os.environ | REFERENCE_ENV,
        capture_output=True,
        text=True,
        check=True,
    )
    enabled = done.stdout
    assert "X86_V4" not in enabled and "AVX512_SKX" not in enabled and "AVX512_ICL" not in enabled
