"""Decoding a run's labels with the codes its log carries.

Every log's metadata holds ``fault_codes`` (:func:`fault_codes`: name -> code of
every kind registered when the run was made), so :func:`decode_labels` reads a
stored run's labels with its own table, whatever the registry
(:data:`fdi.faults.FAULTS`) holds today.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from fdi.faults.kinds import HEALTHY
from fdi.faults.spec import fault_kinds

__all__ = ["HEALTHY_NAME", "decode_labels", "fault_codes"]

#: Name of label code 0 in decoded labels.
HEALTHY_NAME = "healthy"


def fault_codes() -> dict[str, int]:
    """Name -> pinned label code of every registered kind, in code order (a log's table)."""
    return {k.name: k.code for k in fault_kinds()}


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
    names[HEALTHY] = HEALTHY_NAME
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
