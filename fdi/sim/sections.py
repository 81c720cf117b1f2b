"""A scenario's sections as a key by identity, for what the runs of a batch share.

The scenarios of a batch are copies of one (``Scenario.replace(name=..., seed=...)``)
that share their other sections as the same objects, so a result that depends on
those sections only (a fit, the scenario's table but its name and seed) can be found
once per batch by the objects' identities instead of comparing or rebuilding them.
"""

from __future__ import annotations

import dataclasses
import functools
from typing import Any

from fdi.scenario import Scenario

__all__ = ["SectionsKey"]


@functools.cache
def _names(skip: frozenset[str]) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(Scenario) if f.name not in skip)


class SectionsKey:
    """The identities of a scenario's fields other than ``skip``, as a hashable key.

    The key holds the scenario, so the objects whose identities it compares stay
    alive (and their identities unique) while the key does: two keys are equal only
    when every field but ``skip`` is the same object in both scenarios.

    Args:
        scenario: The scenario.
        skip: Field names left out (those in which the runs differ).
    """

    __slots__ = ("_ids", "scenario")

    def __init__(self, scenario: Scenario, skip: frozenset[str]) -> None:
        self.scenario = scenario
        self._ids = (skip, *(id(getattr(scenario, n)) for n in _names(skip)))

    def __hash__(self) -> int:
        return hash(self._ids)

    def __eq__(self, other: Any) -> bool:
        return isinstance(other, SectionsKey) and other._ids == self._ids
