"""False alarms of the fitting procedure: fault-free operation reports over training draws.

A fit's thresholds are one draw of its training runs' noise seeds
(``[diagnosis.training] seed``, ``benchmarks/operation.py --training-seed``), so the
false-alarm rate of one fit is that of one draw. This script joins fault-free-only
reports of ``benchmarks/operation.py`` (``--fault-free-only``) by training draw and
prints, as JSON, per draw and pooled over the draws:

- the primary decision's false alarms, the hours and the rate with its exact
  (Garwood) 95 % interval (:func:`fdi.detect.rates.poisson_interval`);
- the draw's primary thresholds per channel (the report's ``fit.thresholds``) and the
  evaluation seeds and commits its reports ran on;
- whether the draws' counts vary more than Poisson counts of one rate do
  (:func:`dispersion`: the conditional test of Poisson homogeneity, exact).

Reports are joined into one draw when their fits have the same thresholds, channel for
channel: the thresholds are a function of the training draw (the identification and the
Kalman intensity do not depend on it), and equal thresholds on every channel mean the
same draw. ``--markdown PAGE`` writes the section between the page's
``<!-- operation-draws:begin -->`` and ``<!-- operation-draws:end -->`` markers
(``--marker NAME``: between ``<!-- NAME:begin -->`` and ``<!-- NAME:end -->``, so that
one page holds the sections of several robots or fits)::

    python benchmarks/operation_draws.py --from docs/operation-arm2dof-draw-*.json \\
        --markdown docs/operation.md
    python benchmarks/operation_draws.py --from docs/operation-ur5-draw-*.json \\
        --markdown docs/operation.md --marker operation-draws-ur5
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from scipy import stats

from fdi.detect.rates import poisson_interval
from fdi.errors import ConfigError

sys.path.insert(0, str(Path(__file__).resolve().parent))
from operation import write_between  # noqa: E402

BEGIN, END = "<!-- operation-draws:begin -->", "<!-- operation-draws:end -->"

#: What a marker name may hold: lower-case letters, digits and inner hyphens.
_MARKER = re.compile(r"[a-z0-9]+(-[a-z0-9]+)*")

#: Relative tolerance when comparing a possible outcome's statistic with the observed one.
_TIE = 1e-9


def markers(name: str) -> tuple[str, str]:
    """The page markers ``<!-- name:begin -->`` and ``<!-- name:end -->`` of a section.

    Raises:
        ConfigError: On a name that is not lower-case letters and digits joined by
            single hyphens (``operation-draws-ur5``).
    """
    if not _MARKER.fullmatch(name):
        raise ConfigError(
            f"must be lower-case letters and digits joined by single hyphens "
            f"(e.g. operation-draws-ur5), got {name!r}",
            key="marker",
        )
    return f"<!-- {name}:begin -->", f"<!-- {name}:end -->"


def dispersion(counts: Sequence[int], hours: Sequence[float]) -> dict[str, Any]:
    """The conditional test of Poisson homogeneity of counts over exposures.

    Under one rate, counts ``n_i`` in exposures ``T_i`` given their total ``N`` are
    multinomial with ``p_i = T_i / sum T``. The statistic is Pearson's

        X² = sum_i (n_i - E_i)² / E_i,    E_i = N p_i,

    (the index of dispersion for equal exposures) and ``p_exact`` is the probability,
    under that multinomial, of an outcome with ``X²`` at least the observed one (every
    outcome enumerated); ``p_chi2`` is the ``chi²(k - 1)`` approximation.

    Args:
        counts: Events per group, ``>= 0``, at least two groups.
        hours: Each group's exposure, h, ``> 0``.

    Returns:
        ``statistic``, ``df``, ``p_exact``, ``p_chi2`` (1 for ``N = 0``).

    Raises:
        ConfigError: On fewer than two groups, unequal lengths, a count that is not an
            integer >= 0 or an exposure that is not finite and positive.
    """
    n = [int(c) for c in counts]
    t = [float(h) for h in hours]
    if len(n) != len(t) or len(n) < 2:
        raise ConfigError(
            f"needs >= 2 groups of counts and hours, got {len(n)} and {len(t)}", key="counts"
        )
    if any(c < 0 or c != c0 for c, c0 in zip(n, counts, strict=True)):
        raise ConfigError(f"must be integers >= 0, got {list(counts)}", key="counts")
    if not all(math.isfinite(h) and h > 0 for h in t):
        raise ConfigError(f"must be finite and > 0 h, got {t}", key="hours")
    total, k = sum(n), len(n)
    if total == 0:
        return {"statistic": 0.0, "df": k - 1, "p_exact": 1.0, "p_chi2": 1.0}
    p = [h / sum(t) for h in t]

    def pearson(x: Sequence[int]) -> float:
        return sum((xi - total * pi) ** 2 / (total * pi) for xi, pi in zip(x, p, strict=True))

    observed = pearson(n)
    p_exact = 0.0
    # every composition of `total` into k parts (stars and bars)
    for bars in itertools.combinations(range(total + k - 1), k - 1):
        edges = (-1, *bars, total + k - 1)
        x = [edges[i + 1] - edges[i] - 1 for i in range(k)]
        if pearson(x) >= observed * (1 - _TIE) - _TIE:
            p_exact += float(stats.multinomial.pmf(x, total, p))
    return {
        "statistic": observed,
        "df": k - 1,
        "p_exact": min(1.0, p_exact),
        "p_chi2": float(stats.chi2.sf(observed, k - 1)),
    }


def _seed_of(rep: dict[str, Any]) -> int:
    """The report's ``[diagnosis.training] seed`` (0: the fit's own draw)."""
    return int(((rep.get("diagnosis_overrides") or {}).get("training") or {}).get("seed", 0))


def draws(reports: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The reports joined by training draw, each draw's false alarms, and the pool.

    Args:
        reports: Fault-free-only reports of ``benchmarks/operation.py`` of one robot.

    Returns:
        ``draws`` (in order of first appearance): ``training_seed``, ``thresholds``,
        ``seeds``, ``commits``, ``hours``, ``false_alarms``, ``per_hour``,
        ``per_hour_95``; ``pooled``: the same summed over the draws, with ``mean_rate``
        (the draws' rates averaged, each draw weighted once); ``dispersion``
        (:func:`dispersion` of the draws' counts, with ``None`` for one draw).

    Raises:
        SystemExit: On a report that is not fault-free-only, reports of two robots, or
            two reports of one draw with the same evaluation seed (the same runs twice).
    """
    groups: dict[str, dict[str, Any]] = {}
    robots = {r["robot"] for r in reports}
    if len(robots) > 1:
        raise SystemExit(f"reports of one robot only, got {sorted(robots)}")
    for rep in reports:
        if not rep.get("fault_free_only"):
            raise SystemExit(f"{rep.get('command')}: not a --fault-free-only report")
        pooled = rep["fault_free_pooled"]["primary"]
        key = json.dumps(rep["fit"]["thresholds"], sort_keys=True)
        g = groups.setdefault(
            key,
            {
                "training_seed": _seed_of(rep),
                "thresholds": rep["fit"]["thresholds"],
                "seeds": [],
                "commits": [],
                "hours": 0.0,
                "false_alarms": 0,
                "_runs": set(),
            },
        )
        runs = {(rep["seed"], name) for name in rep["families"]}
        if runs & g["_runs"]:
            raise SystemExit(f"seed {rep['seed']}: the same runs in two reports of one draw")
        g["_runs"] |= runs
        if rep["seed"] not in g["seeds"]:
            g["seeds"].append(rep["seed"])
        if rep["commit"] not in g["commits"]:
            g["commits"].append(rep["commit"])
        g["hours"] += float(pooled["hours"])
        g["false_alarms"] += int(pooled["false_alarms"])
    out = []
    for g in groups.values():
        g.pop("_runs")
        out.append({**g, **_rate(g["false_alarms"], g["hours"])})
    total = sum(g["false_alarms"] for g in out)
    hours = sum(g["hours"] for g in out)
    pool = {
        "draws": len(out),
        "hours": round(hours, 4),
        "false_alarms": total,
        **_rate(total, hours),
        "mean_rate": round(sum(g["per_hour"] for g in out) / len(out), 4) if out else None,
    }
    test = (
        dispersion([g["false_alarms"] for g in out], [g["hours"] for g in out])
        if len(out) > 1
        else None
    )
    return {"robot": next(iter(robots), None), "draws": out, "pooled": pool, "dispersion": test}


def _rate(count: int, hours: float) -> dict[str, Any]:
    lo, hi = poisson_interval(count, hours)
    return {"per_hour": round(count / hours, 4), "per_hour_95": [round(lo, 4), round(hi, 4)]}


def _num(x: float) -> str:
    return f"{x:.3g}"


def markdown(got: dict[str, Any], command: str) -> str:
    """The section of :func:`draws`: a row per draw, the pooled row and the test."""
    names = list(dict.fromkeys(k for g in got["draws"] for k in g["thresholds"]))
    out = [
        f"### {got['robot']}: fault-free operation over {len(got['draws'])} training draws "
        f"({command})",
        "",
        "| training seed | primary thresholds ("
        + ", ".join(names)
        + ") | evaluation seeds | commits | hours | primary false alarms | per hour [95 %] |",
        "|---|---|---|---|---|---|---|",
    ]
    for g in got["draws"]:
        lo, hi = g["per_hour_95"]
        out.append(
            f"| {g['training_seed']} | "
            + " / ".join(
                f"{g['thresholds'][k]:.4g}" if k in g["thresholds"] else "—" for k in names
            )
            + f" | {', '.join(map(str, g['seeds']))} | {', '.join(g['commits'])} | "
            f"{g['hours']:.4g} | {g['false_alarms']} | {_num(g['per_hour'])} "
            f"[{_num(lo)}, {_num(hi)}] |"
        )
    p = got["pooled"]
    lo, hi = p["per_hour_95"]
    out.append(
        f"| **pooled** ({p['draws']} draws) | | | | {p['hours']:.4g} | {p['false_alarms']} | "
        f"{_num(p['per_hour'])} [{_num(lo)}, {_num(hi)}] |"
    )
    out.append("")
    d = got["dispersion"]
    if d is not None:
        out.append(
            f"The draws' rates averaged with equal weight: {_num(p['mean_rate'])}/h. "
            f"Poisson homogeneity of the draws' counts over their hours: "
            f"X² = {d['statistic']:.3g} on {d['df']} df, exact conditional p = "
            f"{d['p_exact']:.3g} (χ² approximation {d['p_chi2']:.3g})."
        )
        out.append("")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> None:
    """Join the reports, print the JSON, write the page section when asked."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--from", dest="inputs", type=Path, nargs="+", required=True,
        help="fault-free-only JSON reports of benchmarks/operation.py",
    )  # fmt: skip
    parser.add_argument("--markdown", type=Path, default=None, help="page to write the table in")
    parser.add_argument(
        "--marker", default="operation-draws",
        help="the section's marker name on the page: <!-- NAME:begin --> ... <!-- NAME:end -->",
    )  # fmt: skip
    args = parser.parse_args(argv)
    begin, end = markers(args.marker)
    reports = [json.loads(p.read_text(encoding="utf-8")) for p in args.inputs]
    got = draws(reports)
    print(json.dumps(got, indent=1))
    if args.markdown is not None:
        command = "python benchmarks/operation_draws.py --from " + " ".join(
            str(p) for p in args.inputs
        )
        write_between(args.markdown, begin, end, markdown(got, command))


if __name__ == "__main__":
    main()
