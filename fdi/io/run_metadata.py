"""The Metadata records of a run log: what they hold, how they are built and read back.

Records (maps of strings), in the order written:

- ``pin-fdi``: format version, package version, git revision, run name, status,
  seed, step count, joints, event count, epoch, and the scenario's ``dt_s`` and
  ``duration_s`` as given (``repr`` of the floats);
- ``scenario``: its text, format and JSON (``Scenario.from_toml(text)`` rebuilds it);
- ``run.metadata`` and ``run.metrics``: one JSON value per key of
  :attr:`Run.metadata` / :attr:`Run.metrics`.
"""

from __future__ import annotations

import functools
import json
import subprocess
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from fdi import _toml
from fdi._config import drop_none
from fdi._version import __version__
from fdi.errors import LogFormatError
from fdi.io.encode import EPOCH_ISO, EPOCH_NS
from fdi.io.reader import McapLog
from fdi.records import Run

__all__ = [
    "FORMAT_VERSION",
    "ScenarioRecord",
    "git_revision",
    "metadata_records",
    "read_info",
    "read_json_record",
]

#: Version of the run-log file layout; :func:`fdi.io.load_run` reads this version only.
FORMAT_VERSION = "1"


@functools.lru_cache(maxsize=1)
def git_revision() -> str:
    """The git revision of the pin-fdi checkout this module runs from (cached).

    Returns:
        The commit hash, with ``"-dirty"`` when tracked files have changes, or
        ``"unknown"`` when pin-fdi is not run from a git checkout (e.g. installed
        from a wheel) or git is unavailable.
    """
    root = Path(__file__).resolve().parents[2]

    def git(*args: str) -> str:
        return subprocess.run(
            ["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10, check=True
        ).stdout.strip()

    try:
        top, rev = git("rev-parse", "--show-toplevel", "HEAD").split("\n")
        if Path(top).resolve() != root:
            return "unknown"
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, ValueError, subprocess.SubprocessError):
        return "unknown"
    return rev + ("-dirty" if dirty else "")


@dataclass(frozen=True)
class ScenarioRecord:
    """The scenario a run log records, with the defaults taken from the run.

    Attributes:
        text: The scenario file's text (TOML or JSON).
        format: ``"toml"`` or ``"json"``: the format of ``text``.
        scenario: The scenario as a JSON-compatible mapping, or ``None``.
        seed: The scenario's seed, or ``None``.
    """

    text: str
    format: str
    scenario: Mapping[str, Any] | None
    seed: Any

    @classmethod
    def of(
        cls,
        run: Run,
        target: Path,
        *,
        text: str,
        scenario: Mapping[str, Any] | None,
        format: str,
        seed: int | None,
    ) -> ScenarioRecord:
        """The record of :func:`fdi.io.write_run`'s scenario arguments.

        ``seed`` defaults to ``run.metadata["seed"]``, ``scenario`` to
        ``run.metadata["scenario"]`` (a mapping), and ``text`` to the TOML of ``scenario``.

        Raises:
            LogFormatError: If the scenario cannot be stored as TOML.
        """
        if seed is None:
            seed = run.metadata.get("seed")
        if scenario is None and isinstance(run.metadata.get("scenario"), Mapping):
            scenario = run.metadata["scenario"]
        if scenario is not None and not text:
            text, format = _scenario_toml(scenario, target), "toml"
        return cls(text=text, format=format, scenario=scenario, seed=seed)


def metadata_records(
    run: Run,
    target: Path,
    scenario: ScenarioRecord,
    *,
    n_steps: int,
    nv: int,
    n_events: int,
    git_rev: str | None,
) -> dict[str, dict[str, str]]:
    """The run log's Metadata records by name, in the order they are written.

    Args:
        run: The run (name, status, metadata, metrics).
        target: The file written, for error messages.
        scenario: The scenario recorded.
        n_steps: Control steps in the log.
        nv: Joints.
        n_events: Events in the log.
        git_rev: Git revision to record; defaults to :func:`git_revision`.

    Raises:
        LogFormatError: If the scenario, a metadata or a metric value cannot be stored as JSON.
    """
    seed = scenario.seed
    return {
        "pin-fdi": {
            "format_version": FORMAT_VERSION,
            "fdi_version": __version__,
            "git_revision": git_revision() if git_rev is None else git_rev,
            "name": run.name,
            "status": run.status,
            "seed": "" if seed is None else str(seed),
            "n_steps": str(n_steps),
            "nv": str(nv),
            "events": str(n_events),
            "epoch": EPOCH_ISO,
            "epoch_ns": str(EPOCH_NS),
            "log_time": "epoch_ns + round(t * 1e9); t exactly in /reference.t",
            **_timing(scenario.scenario),
        },
        "scenario": {
            "format": scenario.format,
            "text": scenario.text,
            "json": (
                "" if scenario.scenario is None else _json(scenario.scenario, target, "scenario")
            ),
        },
        "run.metadata": _json_map(run.metadata, target, "metadata"),
        "run.metrics": _json_map(run.metrics, target, "metrics"),
    }


def read_info(log: McapLog) -> dict[str, str]:
    """The ``pin-fdi`` record of a run log, of the format version this pin-fdi reads.

    Raises:
        LogFormatError: If the file has no ``pin-fdi`` record or another format version.
    """
    if "pin-fdi" not in log.metadata_names:
        raise LogFormatError(
            f"{log.path}: not a pin-fdi run log (no 'pin-fdi' metadata record; it has "
            f"{list(log.metadata_names)})"
        )
    info = log.metadata("pin-fdi")
    if info.get("format_version") != FORMAT_VERSION:
        raise LogFormatError(
            f"{log.path}: run-log format version {info.get('format_version')!r}; this pin-fdi "
            f"reads version {FORMAT_VERSION!r}"
        )
    return info


def read_json_record(log: McapLog, name: str) -> dict[str, Any]:
    """A metadata record whose every value is JSON (``run.metadata``, ``run.metrics``), decoded.

    Raises:
        LogFormatError: Naming the file and the record when a value is not JSON.
    """
    try:
        return {k: json.loads(v) for k, v in log.metadata(name).items()}
    except json.JSONDecodeError as e:
        raise LogFormatError(f"{log.path}: metadata record {name!r} holds bad JSON: {e}") from e


# -- helpers -------------------------------------------------------------------------------
def _is_section(value: Any) -> bool:
    """Whether TOML writes ``value`` as a ``[section]`` (a table or a list of tables)."""
    if isinstance(value, Mapping):
        return True
    return (
        isinstance(value, list | tuple)
        and bool(value)
        and all(isinstance(v, Mapping) for v in value)
    )


@functools.lru_cache(maxsize=512)
def _section_toml(key: str, plain: str) -> str:
    """The TOML of the top-level section ``key`` whose plain values have the JSON ``plain``."""
    return _toml.dumps({key: drop_none(json.loads(plain))})


def _scenario_toml(scenario: Mapping[str, Any], target: Path) -> str:
    """The scenario's TOML; a ``None`` entry is left out (TOML has no null: absent = default).

    The text is that of :func:`fdi._toml.dumps`: the top-level values, then each
    section after a blank line. The scenarios of a batch differ in their name and seed
    (top-level values) and share most sections, so each section's text is kept by the
    JSON of its values and written once per process.
    """
    try:
        clean = {k: v for k, v in scenario.items() if v is not None}
        top = {k: v for k, v in clean.items() if not _is_section(v)}
        parts = [_toml.dumps(top)] if top else []
        for key, value in clean.items():
            if _is_section(value):
                try:
                    plain = json.dumps(value, allow_nan=True)
                except (TypeError, ValueError):  # not plain JSON: written as it is
                    parts.append(_toml.dumps({key: drop_none(value)}))
                else:
                    parts.append(_section_toml(key, plain))
        return "\n".join(parts) if parts else _toml.dumps({})
    except TypeError as e:
        raise LogFormatError(f"{target}: the scenario cannot be stored as TOML: {e}") from e


def _timing(scenario: Mapping[str, Any] | None) -> dict[str, str]:
    """The scenario's period and duration as given (``repr``), not from the samples.

    ``t[-1] - t[0]`` of ``n`` samples is one period short of the duration, and a
    difference of sample times is not the period to the last bit.
    """
    out = {}
    for key, name in (("dt", "dt_s"), ("duration", "duration_s")):
        value = None if scenario is None else scenario.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool):
            out[name] = repr(float(value))
    return out


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-serialisable")


def _json(value: Any, target: Path, what: str) -> str:
    try:
        return json.dumps(value, default=_json_default, ensure_ascii=False)
    except (TypeError, ValueError) as e:
        raise LogFormatError(
            f"{target}: {what} cannot be stored as JSON ({e}); use str, int, float, bool, None, "
            "lists and dicts"
        ) from e


def _json_map(values: Mapping[str, Any], target: Path, what: str) -> dict[str, str]:
    out = {}
    for key, value in values.items():
        if not isinstance(key, str):
            raise LogFormatError(f"{target}: Run.{what} key {key!r} is not a string")
        out[key] = _json(value, target, f"Run.{what}[{key!r}]")
    return out
