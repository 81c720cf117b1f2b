"""Every registered observer passes the family's conformance check; a broken one fails it."""

from __future__ import annotations

import pytest
from toy_plugins import LOWPASS, LowPassResidual

from fdi.errors import ConformanceError
from fdi.observers import OBSERVERS, SHIPPED_OBSERVERS, ObserverEntry, check_observer
from fdi.robot import Robot

ROBOTS = {name: Robot.load(name) for name in ("arm2dof", "ur5")}


@pytest.mark.parametrize("robot", sorted(ROBOTS))
@pytest.mark.parametrize("entry", [*SHIPPED_OBSERVERS, LOWPASS], ids=lambda e: e.name)
def test_every_observer_passes_the_conformance_check(entry, robot):
    if entry is LOWPASS:
        with OBSERVERS.registered(LOWPASS):
            check_observer("lowpass", ROBOTS[robot])
    else:
        check_observer(entry.name, ROBOTS[robot])


class _Leaky(LowPassResidual):
    """Keeps its low-pass state over a reset (a re-run starts where the last one ended)."""

    def _reset(self, batch):
        keep = self.lowpass
        super()._reset(batch)
        if keep.shape == self.lowpass.shape:
            self.lowpass = keep


class _Flat(LowPassResidual):
    """Declares a per-joint output but holds one value per row."""

    def step(self, terms):
        super().step(terms)
        self.flat = self.lowpass.sum(axis=1)
        return self._residual


@pytest.mark.parametrize(
    ("cls", "attr", "rule"),
    [(_Leaky, "lowpass", "re-run after reset differs"), (_Flat, "flat", r"declared \(3, 2\)")],
)
def test_an_observer_that_breaks_a_rule_is_named_with_the_rule(cls, attr, rule):
    channel = LOWPASS.channel
    entry = ObserverEntry(
        "broken", lambda ctx: cls(ctx.robot, ctx.dt, 100.0), channel, attributes={"lowpass": attr}
    )
    with pytest.raises(ConformanceError, match=f"observer 'broken': .*{rule}"):
        check_observer(entry, ROBOTS["arm2dof"])
