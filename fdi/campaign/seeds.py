"""The noise seed of each run of a campaign, derived from the campaign seed and the run.

Every run of a campaign gets its own noise draw, so that a category's runs are
independent trials (what the Wilson and AUROC intervals of the report assume).
A run's seed is a function of the campaign's ``seed`` and the run's identity
only, not of its position in the plan, so that adding a fault type or a size to
a grid keeps the seeds of the runs already there::

    identity = "<controller>|<kind>|<fault>|<repeat>|<occurrence>"
    words    = the 8 little-endian 32-bit words of SHA-256(identity)
    seed     = SeedSequence([campaign seed, *words]).generate_state(1, uint64)[0] >> 1

``kind`` is ``nominal`` or ``fault``, ``fault`` the fault's text
(:func:`fdi.faults.format_fault`, empty for a fault-free run), ``repeat`` the
repeat (or, for a random sample, the draw) index, and ``occurrence`` counts the
earlier runs of the same identity (a grid that lists a cell twice). The result is
a 63-bit integer (it fits a signed 64-bit column). The physical arm is not drawn
from it: the base scenario's arm is pinned before the runs are made
(:meth:`fdi.Scenario.pin_arm`), so every run is the same arm.
"""

from __future__ import annotations

import hashlib

import numpy as np

__all__ = ["SeedBook", "run_seed", "run_seeds"]


def run_seed(campaign_seed: int, identity: str) -> int:
    """The noise seed of the run ``identity`` of a campaign seeded ``campaign_seed``.

    Args:
        campaign_seed: The campaign's ``seed``, >= 0.
        identity: The run's identity string (see the module docstring).

    Returns:
        A seed in ``[0, 2**63)``.
    """
    digest = hashlib.sha256(identity.encode()).digest()
    words = np.frombuffer(digest, dtype="<u4").tolist()
    state = np.random.SeedSequence([int(campaign_seed), *words]).generate_state(1, np.uint64)
    return int(state[0]) >> 1


#: Constants of NumPy's ``SeedSequence`` (the mixing of O'Neill's ``seed_seq_fe``, 4 words).
_INIT_A, _MULT_A = 0x43B0D7E5, 0x931E8875
_INIT_B, _MULT_B = 0x8B51F9DD, 0x58F38DED
_MIX_L, _MIX_R = 0xCA01F9DD, 0x4973F715
_POOL = 4


def run_seeds(campaign_seed: int, identities: list[str]) -> list[int]:
    """:func:`run_seed` of every identity, the ``SeedSequence`` mixing done on all at once.

    The words each ``SeedSequence([campaign seed, *words])`` mixes are columns of one
    ``uint32`` array (arithmetic modulo 2³², as NumPy's): the same seeds as
    :func:`run_seed`, without building one ``SeedSequence`` per run (a plan of thousands
    of runs spent a fifth of its time there).
    """
    if not identities:
        return []
    head = int(campaign_seed)
    if head < 0:
        raise ValueError(f"campaign seed must be >= 0, got {head}")
    # an int's entropy words (NumPy's): 32 bits each, least significant first
    n_words = max(1, (head.bit_length() + 31) // 32)
    seed_words = [head >> (32 * i) & 0xFFFFFFFF for i in range(n_words)]
    digests = b"".join(hashlib.sha256(i.encode()).digest() for i in identities)
    words = np.frombuffer(digests, dtype="<u4").reshape(len(identities), 8).astype(np.uint32)
    lead = np.broadcast_to(
        np.array(seed_words, dtype=np.uint32), (len(identities), len(seed_words))
    )
    entropy = np.concatenate([lead, words], axis=1)
    h = [_INIT_A]

    def hashmix(value: np.ndarray) -> np.ndarray:
        # value ^= h; h *= MULT_A; value *= h; value ^= value >> 16 (modulo 2^32)
        value = value ^ np.uint32(h[0])
        h[0] = h[0] * _MULT_A & 0xFFFFFFFF
        value = value * np.uint32(h[0])
        return value ^ (value >> np.uint32(16))

    def mix(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        r = np.uint32(_MIX_L) * x - np.uint32(_MIX_R) * y
        return r ^ (r >> np.uint32(16))

    zero = np.zeros(len(identities), dtype=np.uint32)
    n = entropy.shape[1]
    pool = [hashmix(entropy[:, i] if i < n else zero) for i in range(_POOL)]
    for src in range(_POOL):
        for dst in range(_POOL):
            if src != dst:
                pool[dst] = mix(pool[dst], hashmix(pool[src]))
    for src in range(_POOL, n):
        for dst in range(_POOL):
            pool[dst] = mix(pool[dst], hashmix(entropy[:, src]))
    # generate_state(1, uint64): two words from the pool, the first the low half
    hb, out = _INIT_B, []
    for i in range(2):
        value = pool[i] ^ np.uint32(hb)
        hb = hb * _MULT_B & 0xFFFFFFFF
        value = value * np.uint32(hb)
        out.append((value ^ (value >> np.uint32(16))).astype(np.uint64))
    state = out[0] | (out[1] << np.uint64(32))
    return [int(x) >> 1 for x in state]


class SeedBook:
    """Seeds of one campaign's runs, each identity counted as it recurs.

    Args:
        campaign_seed: The campaign's ``seed``.
    """

    def __init__(self, campaign_seed: int) -> None:
        self.campaign_seed = int(campaign_seed)
        self._seen: dict[str, int] = {}

    def identity(
        self, controller: str, kind: str, fault: str, repeat: int, *, family: str = ""
    ) -> str:
        """The identity of the next run with these parts, counted (its seed: :func:`run_seeds`).

        A motion family's run (``family``) has the family's name before its identity:
        ``"<family>/<controller>|..."``; a run of no family keeps the plain identity.
        """
        base = f"{controller}|{kind}|{fault}|{repeat}"
        if family:
            base = f"{family}/{base}"
        occurrence = self._seen.get(base, 0)
        self._seen[base] = occurrence + 1
        return f"{base}|{occurrence}"
