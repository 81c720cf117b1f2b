"""The ``fdi campaign plan|run`` and ``fdi dataset index|report`` commands."""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import Any

from fdi.campaign.options import check_count

__all__ = ["COMMANDS", "add_commands", "dispatch", "report_progress"]

#: Top-level commands this module adds.
COMMANDS = ("campaign", "dataset")


def add_commands(sub: Any) -> None:
    """Add ``campaign`` and ``dataset`` to the ``fdi`` parser's subcommands."""
    camp = sub.add_parser(
        "campaign", help="plan or run a fault-injection campaign into a dataset folder"
    )
    csub = camp.add_subparsers(dest="campaign_command", required=True, metavar="ACTION")
    plan = csub.add_parser(
        "plan", help="count the runs and simulated seconds of a campaign, and estimate its time"
    )
    plan.add_argument("spec", help="shipped campaign name (datasets/campaigns) or TOML path")
    plan.add_argument("--workers", type=int, default=None, help="processes (default: cores)")
    plan.add_argument(
        "--limit",
        type=int,
        default=None,
        help="only a sample of N runs that keeps every fault type and the fault-free runs in "
        "proportion (deterministic)",
    )
    plan.add_argument(
        "--measure",
        action="store_true",
        help="first time a few short fault-free batches here (a few seconds, nothing fitted) "
        "and keep the figures for this robot's later estimates",
    )
    plan.add_argument("--json", action="store_true", help="print the plan as JSON")

    run = csub.add_parser(
        "run",
        help="run a campaign into DIR (re-running into DIR resumes it)",
        description=(
            "Run a campaign's scenarios in lockstep batches on a local process pool or a Dask "
            "cluster, writing DIR/runs/*.mcap, DIR/manifest.parquet and DIR/README.md. "
            "Re-running into the same DIR skips the complete runs and redoes the others."
        ),
    )
    run.add_argument("spec", help="shipped campaign name (datasets/campaigns) or TOML path")
    run.add_argument("--out", type=Path, required=True, help="dataset folder")
    run.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    run.add_argument(
        "--dask", metavar="ADDRESS", default=None, help="run on the Dask scheduler at ADDRESS"
    )
    run.add_argument(
        "--limit",
        type=int,
        default=None,
        help="run only a sample of N runs that keeps every fault type and the fault-free runs "
        "in proportion (deterministic; the same N resumes the same runs)",
    )
    run.add_argument(
        "--resume",
        action="store_true",
        help="resume into DIR (also what a plain re-run does): complete runs are skipped",
    )
    run.add_argument(
        "--batch-size",
        type=int,
        default=None,
        help="runs per lockstep batch (default: the runs shared over the workers, within "
        "--batch-steps and 512 runs)",
    )
    run.add_argument(
        "--batch-steps",
        type=int,
        default=None,
        help="most run-steps (runs x steps) per batch when --batch-size is not given "
        "(default: 5,120,000, the memory cap); Ctrl-C keeps every finished run, and narrower "
        "batches bound the loop time it loses",
    )
    run.add_argument(
        "--report",
        action="store_true",
        help="then write the dataset's report into DIR/report (as `fdi dataset report DIR`)",
    )
    run.add_argument("--json", action="store_true", help="print the result as JSON")

    ds = sub.add_parser("dataset", help="manage a campaign's dataset folder")
    dsub = ds.add_subparsers(dest="dataset_command", required=True, metavar="ACTION")
    idx = dsub.add_parser(
        "index", help="rebuild DIR/manifest.parquet and DIR/README.md from the run logs"
    )
    idx.add_argument("dir", type=Path, help="dataset folder")
    idx.add_argument("--json", action="store_true", help="print the counts as JSON")
    rep = dsub.add_parser(
        "report",
        help="write the dataset's report: index.html, figures (PNG, SVG), tables (CSV) and "
        "summary.json",
        description=(
            "Replay and score every run's detectors at the calibrated thresholds and a sweep "
            "of factors of them, and write DIR/report/index.html (one self-contained file), "
            "the figures as PNG and SVG, the tables as CSV (detection, delays, false_alarms, "
            "roc, auroc, mdf, confusion_class, confusion_joint) and summary.json. The runs are "
            "read one batch at a time: memory stays flat in their number."
        ),
    )
    rep.add_argument("dir", type=Path, help="dataset folder (from `fdi campaign run`)")
    rep.add_argument("--out", type=Path, default=None, help="report folder (default: DIR/report)")
    rep.add_argument(
        "--factors",
        default=None,
        metavar="F,F,...",
        help="threshold factors of the calibrated thresholds the ROC sweeps, e.g. 0.5,1,2 "
        "(default 0.5,0.71,1,1.41,2; each factor replays every detector once more)",
    )
    rep.add_argument(
        "--deadline",
        type=float,
        default=None,
        metavar="S",
        help="detection deadline after onset, s, of the detection probability and the MDF "
        "(default: the campaign's deadline, 0.2 s unless it says otherwise)",
    )
    rep.add_argument(
        "--quiet", action="store_true", help="no progress bar (none is drawn off a terminal)"
    )


def dispatch(args: argparse.Namespace) -> int:
    """Run a parsed ``campaign`` or ``dataset`` command; returns the exit code.

    Raises:
        ConfigError: On an invalid option, before any folder or file is made.
    """
    if args.command == "dataset":
        return _index(args) if args.dataset_command == "index" else _report(args)
    for option in ("workers", "limit", "batch_size", "batch_steps"):
        check_count(getattr(args, option, None), "--" + option.replace("_", "-"), "command line")
    if args.campaign_command == "plan":
        return _plan(args)
    return _run(args)


def _plan(args: argparse.Namespace) -> int:
    from fdi.campaign.estimate import estimate, measure
    from fdi.campaign.executors import default_workers
    from fdi.campaign.plan import budget_text, make_plan
    from fdi.campaign.progress import format_seconds
    from fdi.campaign.spec import load_campaign

    plan = make_plan(load_campaign(args.spec)).limited(args.limit)
    workers = args.workers or default_workers()
    labels = Counter(r.facts["label"] for r in plan.runs)
    splits = Counter(r.facts["split"] for r in plan.runs)
    out: dict[str, Any] = {
        "campaign": plan.spec.name,
        "spec_hash": plan.spec_hash,
        "runs": len(plan),
        "run_steps": plan.run_steps,
        "simulated_s": plan.simulated_seconds,
        "per_label": dict(sorted(labels.items())),
        "per_split": dict(sorted(splits.items())),
    }
    budget = budget_text(plan)
    if budget is not None:
        out["warning"] = budget
    if args.measure:
        measure(plan)
    est = estimate(plan, workers)
    out["estimate"] = {
        "seconds": round(est.seconds, 1),
        "low_s": round(est.low_s, 1),
        "high_s": round(est.high_s, 1),
        "source": est.cost.source,
        "figures": est.cost.detail,
        "uncertainty": est.cost.uncertainty,
        "workers": est.workers,
        "batches": est.batches,
        "run_steps_per_s_per_worker": round(est.run_steps_per_s),
        "fitting_steps": est.fitting_steps,
        "fitting_s": round(est.fitting_s, 1),
    }
    if args.json:
        return _print_json(out)
    print(f"campaign {out['campaign']} (spec hash {out['spec_hash']})")
    print(
        f"runs: {out['runs']}  simulated: {out['simulated_s']:.0f} s "
        f"({out['run_steps']:,} run-steps)"
    )
    print("per label: " + ", ".join(f"{k} {v}" for k, v in out["per_label"].items()))
    print("per split: " + ", ".join(f"{k} {v}" for k, v in out["per_split"].items()))
    if "warning" in out:
        print(f"warning: {out['warning']}")
    e = out["estimate"]
    within = f"{e['uncertainty']:.0%}" if e["uncertainty"] < 1 else "a factor 2"
    print(
        f"estimate: {format_seconds(e['seconds'])} ({format_seconds(e['low_s'])} to "
        f"{format_seconds(e['high_s'])}) with {e['workers']} worker(s) in {e['batches']} "
        f"batch(es), about {e['run_steps_per_s_per_worker']:,} run-steps/s each"
    )
    print(f"  from the {e['figures']}, stated within {within}")
    if e["fitting_steps"]:
        print(
            f"  of which {format_seconds(e['fitting_s'])} for {e['fitting_steps']:,} steps of "
            "fault-free copies fitted on first (none when the fits are cached)"
        )
    return 0


def _run(args: argparse.Namespace) -> int:
    from fdi.campaign.executors import dask_executor
    from fdi.campaign.runner import run_campaign

    client = None
    executor = None
    if args.dask:
        executor, client = dask_executor(args.dask)
    try:
        result = run_campaign(
            args.spec,
            args.out,
            executor=executor,
            workers=args.workers,
            limit=args.limit,
            batch_size=args.batch_size,
            batch_steps=args.batch_steps,
        )
    except KeyboardInterrupt:
        print(
            f"fdi: interrupted; complete runs are kept in {args.out}: run the same command "
            "again to resume",
            file=sys.stderr,
        )
        return 130
    finally:
        if client is not None:
            client.close()
    if args.json:
        report = _dataset_report(result.root) if args.report else None
        _print_json(
            {
                "dataset": str(result.root),
                "manifest": str(result.manifest),
                "planned": result.planned,
                "skipped": result.skipped,
                "ok": result.ok,
                "diverged": result.diverged,
                "failed": result.failed,
                "fits_made": result.fits_made,
                "fits_cached": result.fits_cached,
                "wall_s": round(result.wall_s, 3),
                "counts": [
                    {"label": k[0], "status": k[1], "runs": v} for k, v in result.counts.items()
                ],
                **({"report": str(report.index)} if report is not None else {}),
            }
        )
    else:
        print(result.summary())
        if result.failed:
            print(f"{result.failed} run(s) failed: see the error column of {result.manifest}")
        if args.report:  # after the summary, which an unreportable dataset keeps
            print(f"report: {_dataset_report(result.root).index}")
    return result.exit_code


def _dataset_report(root: Path) -> Any:
    from fdi.analysis.dataset_report import write_report

    return write_report(root, progress=report_progress())


def report_progress(quiet: bool = False) -> Any:
    """A progress bar factory for :func:`~fdi.analysis.dataset_report.write_report`.

    ``None`` (no bar) when ``quiet`` or when stderr is not a terminal.
    """
    if quiet or not sys.stderr.isatty():
        return None
    from fdi.campaign.progress import Progress

    return lambda total: Progress(total, tty=True)


def _report(args: argparse.Namespace) -> int:
    from fdi.analysis.dataset_report import DEFAULT_FACTORS, write_report
    from fdi.errors import ConfigError

    factors: tuple[float, ...] = DEFAULT_FACTORS
    if args.factors is not None:
        try:
            factors = tuple(float(x) for x in args.factors.split(","))
        except ValueError as e:
            raise ConfigError(
                f"expected numbers separated by commas, e.g. 0.5,1,2, got {args.factors!r}",
                key="--factors",
                source="command line",
            ) from e
    result = write_report(
        args.dir,
        args.out,
        factors=factors,
        deadline=args.deadline,
        progress=report_progress(args.quiet),
    )
    print(f"report: {result.index}")
    camp = result.summary.get("campaign")
    if camp and not camp["complete"]:
        print(
            f"the campaign is incomplete: {camp['reported_runs']} of {camp['planned_runs']} "
            "planned runs have a log (run `fdi campaign run` again to resume it)"
        )
    return 0


def _index(args: argparse.Namespace) -> int:
    from fdi.datasets import index_dataset

    df = index_dataset(args.dir)
    counts = df.groupby("status").size().to_dict() if len(df) else {}
    if args.json:
        return _print_json({"dataset": str(args.dir), "runs": len(df), "status": counts})
    shown = ", ".join(f"{v} {k}" for k, v in sorted(counts.items()))
    print(f"{args.dir}/manifest.parquet: {len(df)} runs ({shown})")
    return 0


def _print_json(data: dict[str, Any]) -> int:
    """Print ``data`` as indented JSON on stdout; returns the exit code 0."""
    json.dump(data, sys.stdout, indent=2)
    sys.stdout.write("\n")
    return 0
