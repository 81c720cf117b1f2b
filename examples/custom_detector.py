"""A detector of your own: "|z| above a threshold", registered and run beside the shipped ones.

    python examples/custom_detector.py

A detector is a :class:`fdi.detect.Detector` subclass with a frozen configuration
dataclass, and a :class:`fdi.detect.DetectorEntry` that says what it watches; with
``fit=None`` the generic calibration fits its ``threshold`` to the scenario's
false-alarm target on fault-free copies, as it does for the shipped detectors.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from typing import Any, ClassVar

import numpy as np

import fdi
from fdi.detect import Detector, DetectorEntry, register_detector


@dataclasses.dataclass(frozen=True)
class PeakConfig:
    """``threshold`` on ``|z|``, σ: one for every channel or one per channel (fitted)."""

    kind: ClassVar[str] = "peak"

    threshold: float | tuple[float, ...] = math.inf


class PeakDetector(Detector):
    """Alarm while ``|z| > threshold`` on any channel."""

    kind = "peak"

    def __init__(self, config: PeakConfig, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.config = config

    @property
    def threshold(self) -> np.ndarray:
        """``h`` per channel, ``(nv,)``."""
        return np.broadcast_to(np.asarray(self.config.threshold, dtype=float), (self.nv,)).copy()

    def _reset_state(self) -> None:
        pass

    def _step(self, z: np.ndarray) -> np.ndarray:
        np.abs(z, out=self._stat)  # the statistic is |z|
        return self._stat > self.threshold


PEAK = DetectorEntry(
    "peak", PeakConfig, PeakDetector, ("residual",), "|z|", "σ", description="|z| above h"
)


def main() -> None:
    """Register ``peak``, check it, and run it beside the shipped detectors on one fault."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=6.0, help="run length, s (default 6)")
    args = p.parse_args()
    with register_detector(PEAK):
        fdi.detect.check_detector("peak")  # the conformance check of the plugin
        base = fdi.Scenario.load("arm2dof-nominal").replace(duration=args.duration)
        detectors = (*base.diagnosis.detectors, "peak")
        scenario = base.replace(
            diagnosis=dataclasses.replace(base.diagnosis, detectors=detectors),
            faults=(fdi.parse_fault(f"actuator_bias:joint=2,t={args.duration / 2},size=5"),),
        )
        run = fdi.simulate(scenario)
    print(f"detectors: {', '.join(run.detectors)}")
    h = run.threshold("peak")[-1]  # per channel, at the last step
    print(f"peak thresholds per joint: {', '.join(f'{x:.2f}' for x in h)} σ")
    for e in run.events:
        if e.kind == "detection":
            print(f"  {e.time:.3f} s  {e.message}")


if __name__ == "__main__":
    main()
