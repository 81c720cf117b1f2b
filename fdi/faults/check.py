"""Conformance check of a fault kind (written in the next step)."""

from __future__ import annotations

__all__ = ["check_fault_kind"]


def check_fault_kind(kind: object) -> None:
    """Check a fault kind (not written yet)."""
    raise NotImplementedError
