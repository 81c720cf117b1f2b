"""The ``fdi`` command: run scenarios, list robots and scenarios, inspect run logs."""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from fdi import _interrupt, fit_cli
from fdi._output import check_file
from fdi._version import __version__
from fdi.campaign import cli as campaign_cli
from fdi.errors import ConfigError, FdiError
from fdi.ros2 import cli as ros2_cli

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="fdi",
        description="Model-based fault detection and isolation for URDF robot arms.",
    )
    p.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    run = sub.add_parser(
        "run",
        help="run a scenario with its controller and, for a fuzzy PID, the fixed PID beside it",
        description=(
            "Run a scenario once with its controller and, when that is the fuzzy self-tuning "
            "PID, once more with the fixed PID of the same base gains. Writes one MCAP log per "
            "run and PNG figures to --out, and prints tracking RMSE, peak error and recovery "
            "time after each disturbance for each run."
        ),
    )
    run.add_argument(
        "scenario",
        nargs="?",
        help="shipped scenario name (see `fdi scenarios`) or TOML path; or give --robot",
    )
    run.add_argument(
        "--robot",
        metavar="NAME|URDF",
        help="run the scenario derived from this robot's URDF (see `fdi scenario new`) "
        "instead of a scenario file",
    )
    run.add_argument(
        "--duration", type=float, metavar="S", help="run length, s (default: the scenario's)"
    )
    run.add_argument("--out", type=Path, default=Path("out"), help="output folder (default: out)")
    run.add_argument(
        "--no-compare", action="store_true", help="run only the scenario's own controller"
    )
    run.add_argument("--no-figures", action="store_true", help="do not write PNG figures")
    run.add_argument(
        "--figure-workers",
        type=int,
        default=None,
        metavar="N",
        help="processes drawing the figures side by side, forked from this one (default 1: one "
        "after the other; more pays on idle cores only, each worker costing CPU of its own)",
    )
    run.add_argument("--json", action="store_true", help="print the results as JSON")
    run.add_argument(
        "--report",
        action="store_true",
        help="then write the runs' diagnosis report into OUT/report (see `fdi dataset report`)",
    )
    run.add_argument(
        "--live",
        nargs="?",
        const="127.0.0.1:8765",
        metavar="[HOST:]PORT",
        help="then stream the run's log to the Foxglove app over WebSocket (default "
        "127.0.0.1:8765; needs the extra 'live')",
    )
    run.add_argument(
        "--live-speed",
        type=float,
        default=1.0,
        metavar="X",
        help="playback rate of --live, times real time (default 1)",
    )
    run.add_argument(
        "--live-wait",
        type=float,
        default=60.0,
        metavar="S",
        help="longest wait of --live for a client to subscribe, s (default 60)",
    )
    run.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="TYPE:KEY=VALUE,...",
        help="add a fault, e.g. actuator_bias:joint=2,t=1.0,size=5 (repeatable; types and keys: "
        "`fdi faults`)",
    )
    run.add_argument(
        "--calibration",
        type=Path,
        help="detector calibration set to use (from `fdi calibrate`); default: fit one on "
        "fault-free copies of the scenario",
    )
    run.add_argument(
        "--model",
        help="the observers' model (diagnosis.model): 'nominal', 'identified' (fitted on "
        "fault-free excitation runs of the scenario's arm, checked on held-out motions) or a "
        "model file from `fdi identify`",
    )
    run.add_argument(
        "--calibration-any",
        action="store_true",
        help="use --calibration (or diagnosis.calibration) even if it was fitted for another "
        "sensor model, arm, observer model or detector settings (diagnosis.calibration_check = "
        "false)",
    )
    run.add_argument(
        "--fitted",
        action="append",
        type=Path,
        default=[],
        metavar="FILE",
        help="run on this fit (from `fdi fit`) instead of fitting; it serves the runs of its "
        "scenario (the compared controller is fitted as usual unless another --fitted serves "
        "it); a fit of another scenario is refused naming both fingerprints (repeatable)",
    )
    run.add_argument(
        "--no-cache",
        action="store_true",
        help="fit the scenario's diagnosis (identified model, Kalman intensity, calibration) "
        "anew instead of taking it from the fit cache ($FDI_CACHE_DIR/fits, default "
        "~/.cache/pin-fdi/calibrations/fits)",
    )

    cal = sub.add_parser(
        "calibrate",
        help="fit a scenario's detector thresholds on fault-free runs and save them",
        description=(
            "Run fault-free copies of a scenario (its faults and disturbances removed, seeds "
            "derived from its own), fit every detector's threshold to the scenario's target "
            "false-alarm rate, and save the set as TOML for `fdi run --calibration` or a "
            "scenario's diagnosis.calibration."
        ),
    )
    cal.add_argument("scenario", help="shipped scenario name or TOML path")
    cal.add_argument("--out", type=Path, required=True, help="calibration file to write (.toml)")
    cal.add_argument(
        "--runs", type=int, default=None, help="fault-free runs (default: the scenario's)"
    )
    cal.add_argument(
        "--holdout-runs",
        type=int,
        default=None,
        help="further fault-free runs (new noise seeds) to count each calibrated detector's "
        "false alarms on (default: the scenario's diagnosis.holdout_runs; 0: none)",
    )
    cal.add_argument("--json", action="store_true", help="print the report as JSON")
    cal.add_argument(
        "--no-cache", action="store_true", help="refit even if the fit cache has the fit"
    )

    scenario = sub.add_parser("scenario", help="make scenarios: `fdi scenario new --robot NAME`")
    scenario_sub = scenario.add_subparsers(dest="scenario_command", required=True, metavar="ACTION")
    new = scenario_sub.add_parser(
        "new",
        help="write the scenario derived from a robot's URDF, commented, to edit",
        description=(
            "Derive a fault-free scenario from a robot's URDF (a task ellipse within its "
            "position, velocity and effort limits, pole-placement gains from its inertia, a true "
            "arm with friction scaled from its effort limits) and write it as commented TOML."
        ),
    )
    new.add_argument("--robot", required=True, metavar="NAME|URDF", help="robot name or URDF path")
    new.add_argument("--out", type=Path, required=True, help="scenario file to write (.toml)")
    new.add_argument("--duration", type=float, metavar="S", help="run length, s (default: 10)")
    new.add_argument("--seed", type=int, default=0, help="scenario seed (default: 0)")

    dets = sub.add_parser("detectors", help="list the detector kinds, what they watch and fit")
    dets.add_argument("--json", action="store_true", help="print the list as JSON")

    faults = sub.add_parser("faults", help="list the fault types, their keys and units")
    faults.add_argument("--json", action="store_true", help="print the list as JSON")

    robots = sub.add_parser("robots", help="list the robots that load by name")
    robots.add_argument("--json", action="store_true", help="print the list as JSON")

    scen = sub.add_parser("scenarios", help="list the shipped scenarios")
    scen.add_argument("--json", action="store_true", help="print the list as JSON")

    insp = sub.add_parser("inspect", help="show the channels, counts and metadata of a run log")
    insp.add_argument("file", type=Path, help="an .mcap run log")
    insp.add_argument("--json", action="store_true", help="print the summary as JSON")
    ident = sub.add_parser(
        "identify",
        help="fit link inertias and joint friction to fault-free run logs",
        description=(
            "Fit the arm's link inertias and per-joint viscous and Coulomb friction to "
            "fault-free run logs, and save the model as TOML. A scenario's "
            "diagnosis.model = 'FILE' (or `fdi run --model FILE`) runs its observers on "
            "the model, with the friction taken off the torque they see; "
            "diagnosis.model = 'identified' fits one on fault-free excitation runs of the "
            "scenario's arm. With --holdout, the model's torque-prediction error on other "
            "runs is compared with the URDF's and a model worse on any joint is refused."
        ),
    )
    ident.add_argument("runs", nargs="+", type=Path, metavar="RUN", help="fault-free .mcap logs")
    ident.add_argument("--out", type=Path, required=True, help="model file to write (.toml)")
    ident.add_argument("--robot", help="robot name or URDF path (default: the runs' metadata)")
    ident.add_argument("--json", action="store_true", help="print the fit report as JSON")
    ident.add_argument(
        "--coulomb-velocity",
        type=_coulomb_velocity,
        default=DEFAULT_COULOMB_VELOCITY,
        metavar="V|fit",
        help="velocity scale v_s of the Coulomb term tanh(v / v_s), rad/s, or 'fit' to fit "
        f"it to the runs (default {DEFAULT_COULOMB_VELOCITY:g})",
    )
    ident.add_argument(
        "--holdout",
        nargs="+",
        type=Path,
        default=[],
        metavar="RUN",
        help="fault-free .mcap logs of other motions, not fitted on: the model's torque-"
        "prediction RMS on them is compared with the URDF's per joint, stored and printed, and "
        "a model worse on any joint is refused",
    )
    ident.add_argument(
        "--stribeck",
        action="store_true",
        help="also fit a Stribeck excess and an offset per joint (for excitation runs; with "
        "--holdout, kept only when it predicts the held-out runs better; docs/identification.md)",
    )
    fit_cli.add_commands(sub)
    campaign_cli.add_commands(sub)
    ros2_cli.add_commands(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fdi`` console command.

    Every command ends with at most one line on stderr: an error (an ``OSError``
    too, naming its path and cause), or ``fdi: interrupted`` on Ctrl-C (what was
    complete is kept: logs are written whole or not at all). A reader that stops
    early (``fdi robots | head -1``) ends the command quietly.

    Returns:
        The process exit code: 0 on success, 1 when a run diverged, 2 on bad input,
        130 when interrupted (SIGINT), 141 when stdout was closed (SIGPIPE).
    """
    try:
        _interrupt.restore_default()
        _interrupt.remember()  # from here on Ctrl-C is the KeyboardInterrupt below
        args = _parser().parse_args(argv)
        from fdi.plugins import load_plugins

        load_plugins()  # other packages' detectors, observers and fault kinds
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            code = _dispatch(args)
        sys.stdout.flush()  # a closed pipe shows here, not at exit
        return code
    except KeyboardInterrupt:
        print("fdi: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if _interrupt.interrupted():  # a library that swallowed Ctrl-C and failed after it
            print("fdi: interrupted", file=sys.stderr)
            return 130
        if isinstance(e, FdiError):
            print(f"fdi: error: {_one_line(str(e))}", file=sys.stderr)
            return 2
        reported = _other_error(e)
        if reported is None:
            raise
        return reported


def _other_error(e: Exception) -> int | None:
    """The exit code of an exception that is no :class:`FdiError`; ``None``: not ours to report."""
    if isinstance(e, BrokenPipeError):
        _drop_stdout()
        return 141
    if isinstance(e, OSError):  # a file the toolkit did not wrap: one line naming it and the cause
        where = f"{e.filename}: " if e.filename is not None else ""
        print(f"fdi: error: {where}{_one_line(e.strerror or str(e))}", file=sys.stderr)
        return 2
    return None


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """A warning as one line on stderr: ``fdi: warning: ...``."""
    print(f"fdi: warning: {_one_line(str(message))}", file=sys.stderr)


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "run":
        return _cmd_run(args)
    if args.command == "robots":
        return _cmd_robots(args)
    if args.command == "scenarios":
        return _cmd_scenarios(args)
    if args.command == "calibrate":
        return _cmd_calibrate(args)
    if args.command == "scenario":
        return _cmd_scenario_new(args)
    if args.command == "faults":
        return _cmd_faults(args)
    if args.command == "detectors":
        return _cmd_detectors(args)
    if args.command == "identify":
        return _cmd_identify(args)
    if args.command in fit_cli.COMMANDS:
        return fit_cli.dispatch(args)
    if args.command in campaign_cli.COMMANDS:
        return campaign_cli.dispatch(args)
    if args.command in ros2_cli.COMMANDS:
        return ros2_cli.dispatch(args)
    return _cmd_inspect(args)


def _drop_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's last flush cannot fail again."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):  # stdout is no file descriptor (e.g. captured)
        pass


def _one_line(text: str) -> str:
    return " ".join(text.split())


def _print_json(obj: Any) -> None:
    json.dump(obj, sys.stdout, indent=2, default=str)
    sys.stdout.write("\n")


def _cmd_run(args: argparse.Namespace) -> int:
    from fdi._paper import controller_variants
    from fdi.analysis.scoring_report import diagnosis_rows, format_diagnosis
    from fdi.control import ControllerKind
    from fdi.faults import parse_fault
    from fdi.scenario import Scenario

    if (args.scenario is None) == (args.robot is None):
        raise ConfigError("give a scenario or --robot NAME|URDF, not both or neither", key="run")
    live = None if args.live is None else _live_address(args.live)
    if live is not None and not (args.live_speed > 0 and args.live_wait >= 0):
        raise ConfigError(
            f"--live-speed must be > 0 and --live-wait >= 0 s, got {args.live_speed} and "
            f"{args.live_wait}",
            key="live",
        )
    if args.figure_workers is not None and args.figure_workers < 1:
        raise ConfigError(
            f"--figure-workers must be >= 1, got {args.figure_workers}", key="figure-workers"
        )
    if args.robot is not None:
        duration = {} if args.duration is None else {"duration": args.duration}
        base = Scenario.for_robot(args.robot, **duration)
    else:
        base = Scenario.load(args.scenario)
        if args.duration is not None:
            base = base.replace(duration=args.duration)
    added = tuple(
        parse_fault(text, key=f"--fault[{i}]", source="command line")
        for i, text in enumerate(args.fault)
    )
    if added:
        base = base.replace(faults=base.faults + added)
    if args.calibration is not None:
        base = base.replace(
            diagnosis=dataclasses.replace(base.diagnosis, calibration=str(args.calibration))
        )
    if args.model is not None:
        base = base.replace(diagnosis=dataclasses.replace(base.diagnosis, model=args.model))
    if args.calibration_any:
        base = base.replace(diagnosis=dataclasses.replace(base.diagnosis, calibration_check=False))
    variants = [base.replace(name=f"{base.name}-{base.controller.kind.value}")]
    if base.controller.kind is ControllerKind.FUZZY_PID and not args.no_compare:
        variants += controller_variants(base)
    # imported once the input is valid, so that an error in it is reported at once
    from fdi.analysis import compare, format_table, write_figures
    from fdi.analysis.gain_jitter import jitter_rows
    from fdi.sim.simulate import simulate

    runs = _simulate_variants(variants, args, simulate)
    by_name = {r.name: r for r in runs}
    workers = 1 if args.figure_workers is None else args.figure_workers
    figures = [] if args.no_figures else write_figures(by_name, args.out, workers=workers)
    if not args.no_figures and len(variants) > 2:
        from fdi._paper import write_adaptation_figures

        figures += write_adaptation_figures(variants, by_name, args.out)
    report = None
    if args.report:
        from fdi.analysis.dataset_report import write_report

        logs = [r.path for r in runs if r.path is not None]
        report = write_report(
            logs, args.out / "report", progress=campaign_cli.report_progress()
        ).index
    table = compare(by_name) + jitter_rows(by_name)
    violations = runs[0].metadata.get("limit_violations", [])
    result = {
        "scenario": base.name,
        "limits_relaxed": base.relax_limits,
        "limit_violations": violations,
        "runs": {
            r.name: {"status": r.status, "file": str(r.path), "metrics": r.metrics} for r in runs
        },
        "comparison": table,
        "diagnosis": diagnosis_rows(by_name),
        "events": {
            r.name: [dataclasses.asdict(e) for e in r.events if e.kind in _DIAGNOSIS_EVENTS]
            for r in runs
        },
        "figures": [str(f) for f in figures],
        **({"report": str(report)} if report is not None else {}),
    }
    if args.json:
        _print_json(result)
    else:
        if violations:
            print(f"{base.name}: the reference leaves the joint limits; run with limits relaxed:")
            for v in violations:
                print(f"  {_violation_line(v)}")
        baseline = next((v.name for v in variants if v.name.endswith("-pid")), None)
        if len(variants) > 2:
            from fdi.analysis.gain_jitter import format_variants

            c = base.controller
            own = (
                f"{variants[0].name}: the scenario's controller (fuzzy PID; error rate "
                f"{c.error_rate.value}, error {c.error.value}; gains adapted from the diagnosis: "
                f"{'yes' if base.diagnosis.tolerance.adapt else 'no'}); jitter: std of the "
                "step-to-step gain change away from the disturbances"
            )
            print(own)
            print(format_variants(table, baseline=baseline))
        else:
            print(format_table(table, baseline=baseline))
        text = format_diagnosis(by_name)
        if text:
            print()
            print(text)
        for r in runs:
            print(f"log: {r.path} ({r.status})")
        for f in figures:
            print(f"figure: {f}")
        if report is not None:
            print(f"report: {report}")
    if live is not None and runs[0].path is not None:
        _stream(runs[0].path, live, args.live_speed, args.live_wait)
    return 0 if all(r.status == "ok" for r in runs) else 1


def _simulate_variants(variants: list[Any], args: argparse.Namespace, simulate: Any) -> list[Any]:
    """``fdi run``'s runs in order: those a ``--fitted`` file serves on it, the others fitted."""
    if not args.fitted:
        return list(simulate(variants, log_dir=args.out, cache=not args.no_cache))
    given, _ = fit_cli.split_fitted(variants, args.fitted)
    served = [i for i, f in enumerate(given) if f is not None]
    rest = [i for i, f in enumerate(given) if f is None]
    runs: list[Any] = [None] * len(variants)
    if served:
        done = simulate(
            [variants[i] for i in served], log_dir=args.out, fitted=[given[i] for i in served]
        )
        for i, run in zip(served, done, strict=True):
            runs[i] = run
    if rest:
        done = simulate([variants[i] for i in rest], log_dir=args.out, cache=not args.no_cache)
        for i, run in zip(rest, done, strict=True):
            runs[i] = run
    return runs


def _live_address(text: str) -> tuple[str, int]:
    """``[HOST:]PORT`` of ``--live`` as ``(host, port)``; the host defaults to 127.0.0.1."""
    host, _, port = text.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        number = -1
    if not 0 <= number <= 65535:
        raise ConfigError(
            f"--live {text!r}: give [HOST:]PORT with a port in 0..65535, e.g. 127.0.0.1:8765",
            key="live",
        )
    return host or "127.0.0.1", number


def _stream(log: Path, address: tuple[str, int], speed: float, wait_s: float) -> None:
    from fdi.io.live import stream_log

    def listening(url: str) -> None:
        print(
            f"live: {log.name} on {url} (Foxglove: Open connection, Foxglove WebSocket); "
            f"waiting up to {wait_s:g} s for a client",
            flush=True,
        )

    sent = stream_log(
        log, host=address[0], port=address[1], speed=speed, wait_s=wait_s, on_listen=listening
    )
    print(
        f"live: sent {sent.messages} messages on {sent.channels} channels in {sent.seconds:.1f} s"
    )


_DIAGNOSIS_EVENTS = ("fault_onset", "fault_end", "detection", "isolation", "diverged")


def _cmd_scenario_new(args: argparse.Namespace) -> int:
    from fdi.derive import DEFAULT_DURATION, derive_scenario
    from fdi.derive_toml import derived_toml
    from fdi.scenario import Scenario

    if args.out.suffix != ".toml":
        raise ConfigError(f"{args.out}: the scenario file must end in .toml", key="--out")
    duration = DEFAULT_DURATION if args.duration is None else args.duration
    derivation = derive_scenario(args.robot, duration=duration, seed=args.seed)
    scenario = Scenario.from_dict(derivation.table, source="derived scenario")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(derived_toml(derivation), encoding="utf-8")
    t = scenario.trajectory
    print(
        f"{args.out}: scenario {scenario.name!r} for {scenario.robot!r}: "
        f"ellipse {t.semi_axes} m in ({', '.join(t.axes)}) around {t.center} m, "
        f"period {derivation.period:.4g} s, {scenario.duration:g} s"
    )
    return 0


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from fdi.monitor.wiring import warmup_steps
    from fdi.scenario import Scenario
    from fdi.sim.calibration_report import format_report, report, with_holdout
    from fdi.sim.fit import calibration_scenario, check_holdout_length, fit, holdout_rates

    for flag, value, least in (("--runs", args.runs, 1), ("--holdout-runs", args.holdout_runs, 0)):
        if value is not None and value < least:
            raise ConfigError(f"must be >= {least}, got {value}", key=flag, source="command line")
    if args.out.suffix != ".toml":
        raise ConfigError(
            f"calibration file must end in .toml, got {args.out.name!r}",
            key="--out",
            source="command line",
        )
    scenario = Scenario.load(args.scenario)
    n_holdout = scenario.diagnosis.holdout_runs if args.holdout_runs is None else args.holdout_runs
    n_fit = scenario.diagnosis.calibration_runs if args.runs is None else args.runs
    # before any run: the fault-free time that measures the rate (the held-out check,
    # else the fit's own runs) against the target
    from fdi.detect.rates import budget_warning

    measured, key = (n_holdout, "--holdout-runs") if n_holdout > 0 else (n_fit, "--runs")
    budget = budget_warning(
        scenario.diagnosis.false_alarms_per_hour,
        measured,
        scenario.duration,
        what=f"{scenario.name}: its {'held-out' if n_holdout > 0 else 'calibration'} runs",
        key=key,
    )
    if budget is not None:
        print(f"fdi: warning: {_one_line(budget)}", file=sys.stderr)
    check_file(args.out)  # before the work: a read-only folder, a folder in the way
    if n_holdout > 0:
        check_holdout_length(scenario)
    fitting = calibration_scenario(scenario, args.runs)
    fitted = fit(fitting, cache=not args.no_cache)
    if fitted.calibration is None:
        raise ConfigError(
            "the scenario runs no diagnosis: nothing to calibrate",
            key="diagnosis.enabled",
            source=scenario.name,
        )
    cal = fitted.calibration
    rates = holdout_rates(fitting, cal, n_holdout, fitted=fitted) if n_holdout > 0 else {}
    path = with_holdout(cal, rates).save(args.out)
    warm = scenario.duration - warmup_steps(scenario.diagnosis, scenario.dt) * scenario.dt
    table = report(cal, rates, run_seconds=warm)
    if args.json:
        _print_json({"file": str(path), "fingerprint": cal.fingerprint, **table})
    else:
        print(format_report(table))
        print(f"calibration: {path}")
    return 0


#: ``fdi identify``'s default Coulomb velocity scale, rad/s: ``fdi.identify.DEFAULT_V_S``,
#: repeated so that the parser does not import Pinocchio (a test checks they agree).
DEFAULT_COULOMB_VELOCITY = 0.01


def _coulomb_velocity(text: str) -> float | None:
    """``--coulomb-velocity``: a scale > 0 in rad/s, or ``fit`` (``None``)."""
    if text.strip().lower() == "fit":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not (value > 0.0 and value < float("inf")):
        raise argparse.ArgumentTypeError(f"must be a number > 0 (rad/s) or 'fit', got {text!r}")
    return value


def _cmd_identify(args: argparse.Namespace) -> int:
    from fdi.identify import format_report, identify, report_dict

    check_file(args.out)  # before the work; the file is then replaced whole or kept
    model = identify(
        args.runs,
        args.robot,
        v_s=args.coulomb_velocity,
        holdout=args.holdout,
        stribeck=args.stribeck,
    )
    model.save(args.out)
    if args.json:
        _print_json({**report_dict(model), "path": str(args.out)})
    else:
        print(format_report(model))
        print(f"wrote {args.out}")
    return 0


def _cmd_faults(args: argparse.Namespace) -> int:
    from fdi.faults import fault_kinds

    rows = {kind.name: kind.describe() for kind in fault_kinds()}
    return _print_listing(rows, args.json)


def _cmd_detectors(args: argparse.Namespace) -> int:
    from fdi.detect import DETECTORS, Detector

    def fitter(e: Any) -> str:
        if issubclass(e.config, Detector):
            return f"its fit ({_qualname(e.config)}.fit)"
        return "the theory-or-tail fit" if e.fit is None else _qualname(e.fit)

    rows = {
        e.kind: f"watches {' + '.join(e.watches)}; statistic {e.statistic} ({e.unit}); "
        f"calibrated by {fitter(e)}" + (f"; {e.description}" if e.description else "")
        for e in DETECTORS.entries()
    }
    return _print_listing(rows, args.json)


def _qualname(obj: object) -> str:
    return f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', repr(obj))}"


def _violation_line(v: dict[str, Any]) -> str:
    return str(v.get("message") or v)


def _print_listing(rows: dict[str, str], as_json: bool) -> int:
    """Print name -> description, as JSON or as two aligned columns."""
    if as_json:
        _print_json(rows)
    else:
        width = max(len(n) for n in rows)
        for name, text in rows.items():
            print(f"{name:<{width}}  {text}")
    return 0


def _cmd_robots(args: argparse.Namespace) -> int:
    from fdi.robot import available_robots

    return _print_listing(available_robots(), args.json)


def _cmd_scenarios(args: argparse.Namespace) -> int:
    from fdi.scenario import Scenario, available_scenarios

    rows = {n: Scenario.load(n).description for n in available_scenarios()}
    return _print_listing(rows, args.json)


def _cmd_inspect(args: argparse.Namespace) -> int:
    from fdi.io import inspect_log

    info = inspect_log(args.file)
    if args.json:
        _print_json(info)
        return 0
    print(f"file: {args.file}")
    for key in ("messages", "start_time_ns", "end_time_ns", "duration_s"):
        if key in info:
            print(f"{key}: {info[key]}")
    print("channels:")
    for ch in info["channels"]:
        print(f"  {ch['topic']:<28} {ch['schema']:<28} {ch['count']:>8} messages")
    print("metadata:")
    for name, record in info["metadata"].items():
        print(f"  {name}: {', '.join(sorted(record))}")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
