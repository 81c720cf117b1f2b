"""The observer table: one entry per observer a diagnosis can run, the only place it is declared.

An entry builds the observer for a diagnosis and declares its outputs: each a
per-step series with its shape (per joint or one value), unit and description,
carried by one log channel (:class:`fdi.records.ChannelDecl`). The diagnosis
records what its observers declare, and the run log's channels and
:class:`~fdi.records.Run`'s series are derived from the declarations::

    entry = observer_entry("kalman")
    [s.name for s in entry.outputs]        # ["d_hat", "d_std", "nis"]

A new observer is one module (an :class:`~fdi.observers.base.Observer` whose
attributes hold its outputs after each step) and one :func:`register_observer`
call; the handle it returns undoes the registration.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from fdi._entry_points import load_group
from fdi.errors import ConfigError
from fdi.observers.base import Observer
from fdi.observers.kalman import KalmanObserver
from fdi.observers.momentum import MomentumObserver, MomentumObserverConfig
from fdi.observers.sensor_model import SensorNoise
from fdi.records import (
    DIAGNOSIS_CHANNELS,
    KALMAN_CHANNEL,
    MOMENTUM_CHANNEL,
    ChannelDecl,
    SeriesDecl,
    declare_channel,
    withdraw_channel,
)
from fdi.robot import Robot

__all__ = [
    "SHIPPED_OBSERVERS",
    "ObserverContext",
    "ObserverEntry",
    "ObserverRegistration",
    "observer_entries",
    "observer_entry",
    "observer_names",
    "register_observer",
]


@dataclass(frozen=True)
class ObserverContext:
    """What an observer is built from.

    Attributes:
        robot: The model the observers run on: the nominal one, or the identified
            one of ``diagnosis.model`` (whose friction the diagnosis takes off the
            torque every observer sees; see :mod:`fdi.monitor.pipeline`).
        dt: Control period, s.
        noise: The sensors' noise model.
        diagnosis: The diagnosis settings (:class:`fdi.monitor.DiagnosisSpec`).
    """

    robot: Robot
    dt: float
    noise: SensorNoise
    diagnosis: Any


@dataclass(frozen=True)
class ObserverEntry:
    """One observer of the table.

    Attributes:
        name: Its name in ``diagnosis.observers``.
        build: The observer for a diagnosis.
        channel: Its outputs and their log channel.
        attributes: Output name -> the observer attribute holding it after a step,
            where they differ (default: the output's name).
        description: One line for listings.
    """

    name: str
    build: Callable[[ObserverContext], Observer]
    channel: ChannelDecl
    attributes: Mapping[str, str] = field(default_factory=dict)
    description: str = ""

    @property
    def outputs(self) -> tuple[SeriesDecl, ...]:
        """Its declared outputs."""
        return self.channel.series

    def attribute(self, output: str) -> str:
        """The observer attribute of ``output``."""
        return self.attributes.get(output, output)


_TABLE: dict[str, ObserverEntry] = {}


@dataclass
class ObserverRegistration:
    """A registered observer; :meth:`undo` (or leaving its ``with`` block) removes it."""

    entry: ObserverEntry
    declared: bool

    def undo(self) -> None:
        """Remove the entry and the log channel it declared."""
        if _TABLE.get(self.entry.name) is self.entry:
            del _TABLE[self.entry.name]
            if self.declared:
                withdraw_channel(self.entry.channel.topic)

    def __enter__(self) -> ObserverEntry:
        return self.entry

    def __exit__(self, *exc: object) -> None:
        self.undo()


def register_observer(entry: ObserverEntry) -> ObserverRegistration:
    """Add ``entry`` to the table and its outputs to the log and to :class:`~fdi.records.Run`.

    Raises:
        ConfigError: If the name is taken (a :class:`ValueError` too, as is the one
            raised when the channel's topic or an output name is taken).
    """
    if entry.name in _TABLE:
        raise ConfigError(f"observer {entry.name!r} is registered already", key="name")
    declared = DIAGNOSIS_CHANNELS.get(entry.channel.topic) is not entry.channel
    if declared:
        declare_channel(entry.channel)
    _TABLE[entry.name] = entry
    return ObserverRegistration(entry, declared)


def observer_names() -> tuple[str, ...]:
    """The registered observers, in registration order."""
    return tuple(_TABLE)


def observer_entries() -> tuple[ObserverEntry, ...]:
    """The registered entries, in registration order."""
    return tuple(_TABLE.values())


def observer_entry(name: str) -> ObserverEntry:
    """The entry of ``name``.

    Raises:
        ConfigError: On an unknown name, listing the registered ones.
    """
    if name not in _TABLE:
        load_observer_plugins()
    if name not in _TABLE:
        raise ConfigError(
            f"unknown observer {name!r}; valid: {', '.join(map(repr, _TABLE))}", key="observers"
        )
    return _TABLE[name]


def load_observer_plugins() -> tuple[str, ...]:
    """Register the observers of the ``fdi.observers`` entry points (the first call only).

    Returns:
        The names of the entry points registered by this call.

    Raises:
        PluginError: An entry point that does not import or register.
    """
    return load_group("fdi.observers", register_observer, ObserverEntry)


def _momentum(ctx: ObserverContext) -> Observer:
    return MomentumObserver(
        ctx.robot, ctx.dt, MomentumObserverConfig(gain=ctx.diagnosis.momentum_gain)
    )


def _kalman(ctx: ObserverContext) -> Observer:
    return KalmanObserver(ctx.robot, ctx.dt, ctx.noise, ctx.diagnosis.kalman)


#: The observers of the toolkit; a diagnosis runs both (the isolator reads the
#: momentum residual and the NIS, fault-tolerant control the disturbance estimate).
SHIPPED_OBSERVERS = (
    ObserverEntry(
        "momentum", _momentum, MOMENTUM_CHANNEL, description="generalised-momentum observer"
    ),
    ObserverEntry(
        "kalman", _kalman, KALMAN_CHANNEL, description="Kalman filter on momentum and disturbance"
    ),
)

for _entry in SHIPPED_OBSERVERS:
    register_observer(_entry)
