"""A detector of your own: "|z| above a threshold", one class run beside the shipped ones.

    python examples/custom_detector.py

A detector is one :class:`fdi.Detector` subclass: its parameters in ``__init__``,
``fit`` setting its threshold from the normalised fault-free residual, and
``update`` giving its statistic per sample; a channel is in alarm where the
statistic exceeds the threshold. An instance runs as it is
(``fdi.simulate(s, detectors=[Peak()])``); registered by its name
(``fdi.DETECTORS.register(Peak)``, or the ``fdi.detectors`` entry point of a
package) it is named in scenario files and on the command line.
"""

from __future__ import annotations

import argparse
import math

import numpy as np

import fdi


class Peak(fdi.Detector):
    """|z| above h; fit: h = margin · max |z| over the fault-free data."""

    name = "peak"
    watches = ("residual",)  # the momentum residual of each joint
    statistic_name, unit = "|z|", "σ"

    def __init__(self, threshold: float = math.inf, margin: float = 1.2) -> None:
        self.threshold = threshold  # h, σ: fitted
        self.margin = margin

    def fit(self, z: np.ndarray, dt: float, false_alarms_per_hour: float) -> Peak:
        """H from the normalised fault-free residual z (n, runs, joints)."""
        self.threshold = self.margin * float(np.nanmax(np.abs(z)))
        return self

    def update(self, z: np.ndarray) -> np.ndarray:
        """The statistic |z| of one sample (runs, joints)."""
        return np.abs(z)


def main() -> None:
    """Run ``peak`` beside the shipped detectors on one actuator fault."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=6.0, help="run length, s (default 6)")
    p.add_argument("--margin", type=float, default=1.2, help="h over the fault-free peak")
    args = p.parse_args()
    scenario = fdi.Scenario.load("arm2dof-nominal").replace(
        duration=args.duration,
        faults=(fdi.parse_fault(f"actuator_bias:joint=2,t={args.duration / 2},size=5"),),
    )
    run = fdi.simulate(scenario, detectors=[Peak(margin=args.margin)])
    print(f"detectors: {', '.join(run.detectors)}")
    h = run.threshold("peak")[-1]  # per channel, at the last step
    print(f"peak thresholds per joint: {', '.join(f'{x:.2f}' for x in h)} σ")
    for e in run.events:
        if e.kind == "detection":
            print(f"  {e.time:.3f} s  {e.message}")


if __name__ == "__main__":
    main()
