"""What a fault family is: the class that injects the faults of some kinds over a batch.

A :class:`~fdi.faults.kinds.FaultKind` names its family; a
:class:`~fdi.faults.FaultSchedule` makes one instance of every family that has
faults in its batch, ``family(items, context)``, with the :class:`Items` of the
kinds naming it. The run is split into segments of constant active set; on
entering one the schedule calls ``enter(on)`` (``on``: per entry of the batch,
whether its window holds the step; :meth:`Items.set_active` turns it into the
items' mask), then ``apply`` at every step of the segment. ``reset()`` forgets
latched values before a new run. A family declares its :class:`Stage`, which
fixes where ``apply`` is called and its signature::

    ACTUATOR  apply(tau, k)       tau (B, nv), the torque delivered for the command, in place
    SENSOR    apply(y, c, k)      y (B, nv), measured position (c = 0) or velocity (c = 1), in place
    EXTERNAL  apply(out, q, k)    adds the external torque at the true positions q to out
    FRICTION  apply(out, v, k)    adds a torque at the true velocities v to out
    PLANT     payload_kg (B,)     after enter: the mass each row's true model carries, kg

``k`` is the step index (``t = k dt``). Families of one stage apply in the order
their kinds were registered. :func:`dense`, :class:`Adder`, :class:`Latch` and
:class:`Draws` (seeded random draws) are the helpers the shipped families are written with.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from fdi.faults.kinds import FaultClass, FaultFamily, Stage
from fdi.faults.spec import SensorChannel
from fdi.faults.validate import ResolvedFault
from fdi.robot import Robot

__all__ = ["Adder", "Draws", "FamilyContext", "FaultFamily", "Items", "Latch", "Stage", "dense"]

_NONE = np.zeros(0, dtype=np.intp)
_CHANNELS = {SensorChannel.POSITION: (0,), SensorChannel.VELOCITY: (1,), SensorChannel.BOTH: (0, 1)}


@dataclass(frozen=True)
class FamilyContext:
    """What a family may need besides its items.

    Attributes:
        robot: The nominal arm.
        shape: ``(B, nv)``.
        dt: Control period, s.
        seeds: Per row, the scenario's seed (for random faults without their own).
    """

    robot: Robot
    shape: tuple[int, int]
    dt: float
    seeds: tuple[int, ...]


class Items:
    """Arrays of the faults of some types over a batch.

    A sensor fault on ``channel = both`` gives two items (channels 0 and 1).

    Args:
        entries: Every ``(row, fault)`` of the batch; an item's ``e`` is its
            position here.
        types: Names of the types this family takes.
    """

    def __init__(self, entries: Sequence[tuple[int, ResolvedFault]], types: set[str]):
        sel = []
        for e, (row, f) in enumerate(entries):
            if f.spec.type in types:
                sensor = f.spec.fault_class is FaultClass.SENSOR
                for c in _CHANNELS[f.spec.sensor_channel] if sensor else (0,):
                    sel.append((e, row, f, c))
        self.n = len(sel)
        self.e = np.array([s[0] for s in sel], dtype=np.intp)
        self.row = np.array([s[1] for s in sel], dtype=np.intp)
        self.joint = np.array([-1 if s[2].joint is None else s[2].joint for s in sel], np.intp)
        self.channel = np.array([s[3] for s in sel], dtype=np.intp)
        self.faults = [s[2] for s in sel]
        self.specs = [f.spec for f in self.faults]
        self.size = np.array([s.size if s.size is not None else 0.0 for s in self.specs])
        self.k0 = np.array([f.k_start for f in self.faults], dtype=np.int64)
        self.k1 = np.array([f.k_end for f in self.faults], dtype=np.int64)
        self._mask: dict[tuple[str, int | None], np.ndarray] = {}
        for t in types:
            of_type = np.array([s.type == t for s in self.specs], dtype=bool)
            for ch in (None, 0, 1):
                mask = of_type if ch is None else of_type & (self.channel == ch)
                if mask.any():
                    self._mask[t, ch] = mask
        self._on = np.zeros(self.n, dtype=bool)

    def set_active(self, on: np.ndarray) -> None:
        """Take the batch's active mask ``(E,)`` for the segment being entered."""
        self._on = on[self.e]

    def active(self, fault_type: str, channel: int | None = None) -> np.ndarray:
        """Indices of the active items of one type (by name) and channel."""
        mask = self._mask.get((fault_type, channel))
        if mask is None:
            return _NONE
        return np.flatnonzero(self._on & mask)


def dense(
    shape: tuple[int, int],
    fill: float,
    items: Items,
    sel: np.ndarray,
    values: np.ndarray,
    ufunc: np.ufunc,
) -> np.ndarray | None:
    """``fill`` combined by ``ufunc`` with ``values`` at the items' (row, joint); None if none."""
    if not sel.size:
        return None
    out = np.full(shape, fill)
    ufunc.at(out, (items.row[sel], items.joint[sel]), values)
    return out


class Adder:
    """Adds per-item values into a ``(B, nv)`` array (fancy ``+=`` when no cell repeats)."""

    def __init__(self, items: Items, sel: np.ndarray, nv: int):
        self.sel = sel
        self.index = (items.row[sel], items.joint[sel])
        cells = self.index[0] * nv + self.index[1]
        self.unique = np.unique(cells).size == cells.size
        self.unique_rows = np.unique(self.index[0]).size == sel.size

    def add(self, out: np.ndarray, values: np.ndarray) -> None:
        """``out[row, joint] += values`` per selected item."""
        if self.unique:
            out[self.index] += values
        else:
            np.add.at(out, self.index, values)


class Latch:
    """Values held from the first step of a window a family is applied at (stuck, freeze)."""

    def __init__(self, n: int):
        self.value = np.zeros(n)
        self.done = np.zeros(n, dtype=bool)

    def hold(self, items: Items, sel: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Latch the items not latched yet at their value in ``y``; (mask, values) to hold."""
        rows, cols = items.row[sel], items.joint[sel]
        old = self.done[sel]
        y[rows[old], cols[old]] = self.value[sel[old]]
        self.value[sel[~old]] = y[rows[~old], cols[~old]]
        self.done[sel] = True
        mask = np.zeros(y.shape, dtype=bool)
        values = np.zeros(y.shape)
        mask[rows, cols] = True
        values[rows, cols] = self.value[sel]
        return mask, values


#: Steps per chunk of draws.
CHUNK = 4096
#: Spawn-key tag of fault draws.
STREAM = 0xFA17


class Draws:
    """Standard normal or uniform draws of several fault windows, by chunks of steps.

    Draw ``i`` of a fault window (its ``i``-th step) comes from chunk ``i // CHUNK``,
    whose generator is seeded by ``SeedSequence(entropy, spawn_key=(STREAM, fault,
    channel, chunk))``: ``entropy`` is the fault's own ``seed`` or its scenario's
    seed, ``fault`` its index in the scenario's list. This is ``SeedSequence.spawn``
    written out, under a stream tag of its own so that no other consumer of the
    scenario seed draws the same numbers. So a fault's draws depend on its scenario
    alone, never on the batch it runs in or on the order steps are asked for, and
    only ``CHUNK`` draws per fault are held at a time.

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
