"""The observer registry: one entry per observer a diagnosis can run, the only place it is declared.

An entry builds the observer for a diagnosis and declares its outputs: each a
per-step series with its shape (per joint or one value), unit and description,
carried by one log channel (:class:`fdi.records.ChannelDecl`). The diagnosis
records what its observers declare, and the run log's channels and
:class:`~fdi.records.Run`'s series are derived from the declarations::

    entry = OBSERVERS.get("kalman")
    [s.name for s in entry.outputs]        # ["d_hat", "d_std", "nis"]

A new observer is one module (an :class:`~fdi.observers.base.Observer` whose
attributes hold its outputs after each step) and one entry, registered with
:data:`OBSERVERS` (also ``fdi.OBSERVERS``; the API of every plugin family,
:class:`fdi.plugins.Registry`); registering declares its log channel and
unregistering withdraws it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from fdi.errors import PluginError
from fdi.observers.base import Observer
from fdi.observers.kalman import KalmanObserver
from fdi.observers.momentum import MomentumObserver, MomentumObserverConfig
from fdi.observers.sensor_model import SensorNoise
from fdi.plugins import Registry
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

__all__ = ["OBSERVERS", "SHIPPED_OBSERVERS", "ObserverContext", "ObserverEntry"]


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


#: Topics of the log channels the registry declared (a shipped channel is declared already).
_DECLARED: set[str] = set()


def _admit(item: object, registry: Registry[ObserverEntry]) -> ObserverEntry:
    if not isinstance(item, ObserverEntry):
        raise PluginError(f"observer {item!r}: names a {type(item).__name__}, not an ObserverEntry")
    return item


def _declare(entry: ObserverEntry) -> None:
    """Declare the entry's outputs: its log channel and series of a run (a topic taken: refused)."""
    if DIAGNOSIS_CHANNELS.get(entry.channel.topic) is not entry.channel:
        try:
            declare_channel(entry.channel)
        except ValueError as e:
            raise PluginError(f"observer {entry.name!r}: {e}") from e
        _DECLARED.add(entry.channel.topic)


def _withdraw(entry: ObserverEntry) -> None:
    if entry.channel.topic in _DECLARED:
        _DECLARED.discard(entry.channel.topic)
        withdraw_channel(entry.channel.topic)


#: The observers, by name, in registration order (the shipped ones first).
OBSERVERS: Registry[ObserverEntry] = Registry(
    "observer",
    "fdi.observers",
    name_of=lambda e: e.name,
    admit=_admit,
    added=_declare,
    removed=_withdraw,
)


def _momentum(ctx: ObserverContext) -> Observer:
    return MomentumObserver(
        ctx.robot, ctx.dt, MomentumObserverConfig(gain=ctx.diagnosis.momentum_gain)
    )


def _kalman(ctx: ObserverContext) -> Observer:
    return KalmanObserver(ctx.robot, ctx.dt, ctx.noise, ctx.diagnosis.kalman)


#: The observers of the toolkit; a diagnosis runs both (the isolator reads the
#: momentum residual and the NIS, fault-tolerant control the disturbance estimate).
SHIPPED_OBSERVERS = OBSERVERS.ship(
    (
        ObserverEntry(
            "momentum", _momentum, MOMENTUM_CHANNEL, description="generalised-momentum observer"
        ),
        ObserverEntry(
            "kalman",
            _kalman,
            KALMAN_CHANNEL,
            description="Kalman filter on momentum and disturbance",
        ),
    )
)
