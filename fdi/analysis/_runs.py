"""Runs to compare, as callers give them: labelled in a mapping, or a sequence."""

from __future__ import annotations

from collections.abc import Iterable, Mapping

from fdi.errors import ConfigError
from fdi.records import Run

__all__ = ["RunsLike", "named_runs"]

#: A mapping from legend label to run, or runs labelled by their ``Run.name``.
RunsLike = Mapping[str, Run] | Iterable[Run]


def named_runs(runs: RunsLike) -> dict[str, Run]:
    """Normalise ``runs`` to a non-empty label -> run dict."""
    named = dict(runs) if isinstance(runs, Mapping) else {r.name: r for r in runs}
    if not named:
        raise ConfigError("no runs to plot; pass at least one Run", key="runs")
    for label, run in named.items():
        if not isinstance(run, Run):
            raise ConfigError(f"expected a Run, got {type(run).__name__}", key=f"runs[{label!r}]")
    return named
