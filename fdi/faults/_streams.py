"""Seeded random draws of the faults that have a random part, by chunks of steps.

Draw ``i`` of a fault window (its ``i``-th step) comes from chunk ``i // CHUNK``,
whose generator is seeded by ``SeedSequence(entropy, spawn_key=(STREAM, fault,
channel, chunk))``: ``entropy`` is the fault's own ``seed`` or its scenario's
seed, ``fault`` its index in the scenario's list. This is ``SeedSequence.spawn``
written out, under a stream tag of its own so that no other consumer of the
scenario seed draws the same numbers. So a fault's draws depend on its scenario
alone, never on the batch it runs in or on the order steps are asked for, and
only ``CHUNK`` draws per fault are held at a time.
"""

from __future__ import annotations

import numpy as np

__all__ = ["CHUNK", "STREAM", "Draws"]

#: Steps per chunk of draws.
CHUNK = 4096
#: Spawn-key tag of fault draws.
STREAM = 0xFA17


class Draws:
    """Standard normal or uniform draws of several fault windows.

    Args:
        entropy: Per item, the seed of its draws.
        fault: Per item, the fault's index in its scenario's list.
        channel: Per item, 0 (position) or 1 (velocity).
        k_start: Per item, the first step of its window.
        normal: Standard normal draws if true, else uniform on [0, 1).
    """

    def __init__(
        self,
        entropy: np.ndarray,
        fault: np.ndarray,
        channel: np.ndarray,
        k_start: np.ndarray,
        *,
        normal: bool,
    ) -> None:
        self._entropy = [int(x) for x in entropy]
        self._fault = [int(x) for x in fault]
        self._channel = [int(x) for x in channel]
        self._k_start = np.asarray(k_start, dtype=np.int64)
        self._normal = normal
        self._buf = np.empty((len(self._entropy), CHUNK))
        self._held = np.full(len(self._entropy), -1, dtype=np.int64)

    def chunk(self, item: int, c: int) -> np.ndarray:
        """Draws ``c * CHUNK .. (c + 1) * CHUNK - 1`` of one item."""
        seq = np.random.SeedSequence(
            self._entropy[item], spawn_key=(STREAM, self._fault[item], self._channel[item], c)
        )
        rng = np.random.default_rng(seq)
        return rng.standard_normal(CHUNK) if self._normal else rng.random(CHUNK)

    def values(self, items: np.ndarray, k: int) -> np.ndarray:
        """The draw of step ``k`` for each of ``items`` (all active at ``k``)."""
        i = k - self._k_start[items]
        c = i // CHUNK
        stale = self._held[items] != c
        if stale.any():
            for item, ci in zip(items[stale].tolist(), c[stale].tolist(), strict=True):
                self._buf[item] = self.chunk(item, ci)
                self._held[item] = ci
        return self._buf[items, i % CHUNK]
