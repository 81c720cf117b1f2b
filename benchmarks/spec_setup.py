"""Setup cost of building scenarios: load, replace and prepare, printed as JSON.

Every spec dataclass checks and coerces its fields on construction
(:mod:`fdi._fields`), so loading a scenario, replacing a field and planning a run
pay for those checks. Best of ``--repeat`` timings, in µs of the process's CPU time
per call (a busy machine inflates it less than wall time):

- ``load``: ``Scenario.load(name)`` (TOML parse, every spec built and checked);
- ``replace_seed``: ``scenario.replace(seed=i)`` (a campaign makes one per run);
- ``replace_controller``: ``dataclasses.replace(scenario.controller, error_rate=...)``;
- ``prepare``: :func:`fdi.sim.prepare.prepare` of one scenario with its robot
  loaded, on its ideal copy (planning and fault checks; no identification or
  calibration).

    python benchmarks/spec_setup.py [--scenario paper] [--repeat 7]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time
from collections.abc import Callable

from fdi.scenario import Scenario
from fdi.sim.prepare import RobotCache, prepare


def _best_us(call: Callable[[], object], number: int, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.process_time()
        for _ in range(number):
            call()
        best = min(best, (time.process_time() - start) / number)
    return best * 1e6


def main() -> None:
    """Print the timings as one JSON object."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--scenario", default="paper")
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()

    scenario = Scenario.load(args.scenario).ideal()
    robots = RobotCache()
    prepare([scenario], robots)  # loads the robot once
    seeds = iter(range(10**9))
    controller = scenario.controller
    out = {
        "scenario": args.scenario,
        "load_us": _best_us(lambda: Scenario.load(args.scenario), 20, args.repeat),
        "replace_seed_us": _best_us(lambda: scenario.replace(seed=next(seeds)), 500, args.repeat),
        "replace_controller_us": _best_us(
            lambda: dataclasses.replace(controller, error_rate=controller.error_rate),
            500,
            args.repeat,
        ),
        "prepare_us": _best_us(lambda: prepare([scenario], robots), 5, args.repeat),
    }
    print(json.dumps(out))


if __name__ == "__main__":
    main()
