"""The fault kind registry, and decoding a run's labels with the codes its log carries.

A new fault type is one module (its family, see :mod:`fdi.faults.family`) and
one entry, registered with :data:`FAULTS` (also ``fdi.FAULTS``; the API of every
plugin family, :class:`fdi.plugins.Registry`)::

    from fdi.faults import FAULTS, FaultClass, FaultKind
    FAULTS.register(FaultKind("torque_doubling", FaultClass.ACTUATOR, code=100,
                              family=DoublingFaults, keys=(...), ...))

after which it parses, validates, sizes, plans, runs, labels and lists like a
shipped one (``with FAULTS.registered(kind):`` for a block).

Every log's metadata holds ``fault_codes`` (:func:`fault_codes`: name -> code of
every kind registered when the run was made), so :func:`decode_labels` reads a
stored run's labels with its own table, whatever the registry holds today.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Mapping
from typing import Any

import numpy as np

from fdi.errors import PluginError
from fdi.faults import kinds as _k
from fdi.faults.family import Stage
from fdi.faults.kinds import MAX_CODE, FaultClass, FaultKind
from fdi.faults.spec import FaultSpec
from fdi.plugins import Registry

__all__ = ["FAULTS", "HEALTHY_NAME", "decode_labels", "fault_codes"]

#: Name of label code 0 in decoded labels.
HEALTHY_NAME = "healthy"
_NAME = re.compile(r"[a-z][a-z0-9_]*")
_SPEC_KEYS = {f.name for f in dataclasses.fields(FaultSpec)} - {"type", "t"}
_TARGETS = ("joint", "link", "tool")


def _admit(kind: Any, registry: Registry[FaultKind]) -> FaultKind:
    """``kind`` checked against the registry.

    Raises:
        PluginError: On a code already taken, a code outside 1..127 (0 is
            healthy), a key that is not a field of :class:`~fdi.faults.FaultSpec`,
            a family without a :class:`~fdi.faults.family.Stage`, or a bad target
            (each naming the entry's field and what would be valid).
    """
    if not isinstance(kind, FaultKind):
        raise PluginError(f"fault kind {kind!r}: names a {type(kind).__name__}, not a FaultKind")
    src = f"fault kind {kind.name!r}"
    if not (isinstance(kind.name, str) and _NAME.fullmatch(kind.name)):
        raise PluginError(
            f"expected a lower-case name ([a-z][a-z0-9_]*), got {kind.name!r}",
            key="name",
            source=src,
        )
    if isinstance(kind.code, bool) or not isinstance(kind.code, int):
        raise PluginError(f"expected an integer, got {kind.code!r}", key="code", source=src)
    if not 1 <= kind.code <= MAX_CODE:
        raise PluginError(
            f"must be in 1..{MAX_CODE} (0 is healthy), got {kind.code}", key="code", source=src
        )
    taken = {k.code: k.name for k in registry.entries() if k.name != kind.name}
    if kind.code in taken:
        free = min(c for c in range(1, MAX_CODE + 1) if c not in taken)
        raise PluginError(
            f"code {kind.code} is taken by {taken[kind.code]}; codes are pinned, take a free "
            f"one (the lowest is {free})",
            key="code",
            source=src,
        )
    if not isinstance(kind.fault_class, FaultClass):
        raise PluginError(
            f"expected a FaultClass, got {kind.fault_class!r}; valid: "
            + ", ".join(c.value for c in FaultClass),
            key="fault_class",
            source=src,
        )
    for key in kind.keys:
        if key.name not in _SPEC_KEYS:
            raise PluginError(
                f"key {key.name!r} is not a fault key; valid: {', '.join(sorted(_SPEC_KEYS))}",
                key="keys",
                source=src,
            )
    if not isinstance(getattr(kind.family, "STAGE", None), Stage):
        raise PluginError(
            f"family {kind.family!r} has no STAGE; valid: "
            + ", ".join(f"Stage.{s.name}" for s in Stage),
            key="family",
            source=src,
        )
    if kind.target not in _TARGETS:
        raise PluginError(
            f"unknown target {kind.target!r}; valid: {', '.join(_TARGETS)}",
            key="target",
            source=src,
        )
    return kind


#: The fault kinds, by name, in registration order (the order families of one stage
#: apply; the shipped ones, :mod:`fdi.faults.table`, first).
FAULTS: Registry[FaultKind] = Registry(
    "fault kind",
    "fdi.faults",
    name_of=lambda k: k.name,
    admit=_admit,
    shipped_in="fdi.faults.table",
)


def fault_codes() -> dict[str, int]:
    """Name -> pinned label code of every registered kind, in code order (a log's table)."""
    return {k.name: k.code for k in _k.fault_kinds()}


def decode_labels(labels: Any, codes: Mapping[str, int] | Any | None = None) -> np.ndarray:
    """Fault type names of label codes (``healthy`` for 0), by a run's own code table.

    Args:
        labels: Label codes (any shape), or a run (its ``labels``; its table then
            defaults to its ``metadata["fault_codes"]``).
        codes: Name -> code (a log's ``metadata["fault_codes"]``), or a run whose
            metadata holds it; default the run's own, else the registry's.

    Returns:
        An array of ``str`` of the labels' shape.

    Raises:
        ValueError: On a code the table does not hold.
    """
    if codes is None and hasattr(labels, "metadata"):
        codes = labels
    if hasattr(labels, "labels"):
        labels = labels.labels
    if codes is not None and not isinstance(codes, Mapping):
        codes = codes.metadata.get("fault_codes")
    table = fault_codes() if codes is None else dict(codes)
    names = {int(c): str(n) for n, c in table.items()}
    names[_k.HEALTHY] = HEALTHY_NAME
    arr = np.asarray(labels)
    values, inverse = np.unique(arr, return_inverse=True)
    out = []
    for v in values.tolist():
        code = int(v)
        if code != v or code not in names:
            raise ValueError(
                f"label code {v!r} is not in the run's table; it holds "
                + ", ".join(f"{c} {n}" for c, n in sorted(names.items()))
            )
        out.append(names[code])
    return np.array(out, dtype=str)[inverse].reshape(arr.shape)
