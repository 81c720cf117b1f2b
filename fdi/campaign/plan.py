"""Expand a campaign spec into its runs, checking every scenario before any run starts.

The plan is deterministic: the same spec gives the same runs in the same order
with the same ids, seeds and splits, whatever part of it is run (``--limit``, a
sample that keeps every label in proportion: :meth:`CampaignPlan.limited`) or
resumed. Run ``i`` has the id ``{i:05d}-{what}`` (``what`` is ``nominal`` or
``<type>-j<joint>-<size>``, the size ``5pct`` for a fraction, ``2p5sigma`` in σ
of the residual, ``10sd`` in σ of the measurement noise, ``0p01`` in the type's
unit), its scenario is named after it, and its campaign facts (``facts``) are
stored in its log so that the manifest can be rebuilt from the files. Every run
has its own noise seed, derived from the campaign seed and the run's identity
(:mod:`fdi.campaign.seeds`; a family's name is part of its runs' identity). With
``families`` (:mod:`fdi.campaign.families`), each family's runs follow in the
order of its table, their ``what`` prefixed with its name, and the plan holds the
scenario the fitting runs on (:attr:`CampaignPlan.fit`).
"""

from __future__ import annotations

import dataclasses
import itertools
import warnings
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from fdi.campaign.families import (
    MotionFamily,
    campaign_scenario,
    family_scenario,
    fit_scenario,
    with_tables,
)
from fdi.campaign.seeds import SeedBook, run_seeds
from fdi.campaign.size_axis import SizeUnit
from fdi.campaign.sizes import Sizer
from fdi.campaign.spec import CampaignSpec, FaultGrid, SamplingMode
from fdi.control import ControllerKind
from fdi.errors import ConfigError, FdiError
from fdi.faults import FaultSpec, fault_from_dict, fault_kind, format_fault, validate_faults
from fdi.faults.check import tool_joint_of
from fdi.robot import Robot
from fdi.scenario import Scenario

__all__ = ["CampaignPlan", "PlannedRun", "budget_text", "make_plan"]

#: The fault, size and sizing joint of a fault-free run's facts.
_NONE = (None, None, None)

# What a grid does per type is read from its entry (fdi.faults.table): a kind acting on a
# link or the tool has no joint dimension (sized at the tool's joint, or the first), its
# ``grid`` keys fill what the grid does not give, and its size rule names the key it sizes.


@dataclass(frozen=True)
class PlannedRun:
    """One run of a campaign.

    Attributes:
        index: Position in the plan, from 0.
        run_id: Unique id, also the scenario's name and the log's file stem.
        scenario: The scenario to simulate.
        facts: Campaign facts stored in the run's log (``run.metadata["campaign"]``).
    """

    index: int
    run_id: str
    scenario: Scenario
    facts: dict[str, Any]

    @property
    def group(self) -> tuple[Any, ...]:
        """Runs of one group share a robot and time grid and can run in lockstep."""
        s = self.scenario
        return (s.robot, s.robot_options, s.dt, s.n_steps, s.controller, s.plant.integrator)


@dataclass(frozen=True)
class CampaignPlan:
    """The runs of a campaign, in plan order.

    Attributes:
        spec: The campaign spec.
        base: The base scenario after the spec's overrides (fault-free).
        runs: Every run.
        spec_hash: :meth:`CampaignSpec.digest` of the spec.
        fit: The scenario the model, the Kalman intensity and the thresholds are
            fitted on, once for every run, when the campaign names one (``fit``) or
            has families (then the base); ``None``: fitted on the base and the
            runs' own controllers (:mod:`fdi.campaign.fits`).
    """

    spec: CampaignSpec
    base: Scenario
    runs: tuple[PlannedRun, ...]
    spec_hash: str
    fit: Scenario | None = None

    def __len__(self) -> int:
        return len(self.runs)

    def __iter__(self) -> Iterator[PlannedRun]:
        return iter(self.runs)

    @property
    def run_steps(self) -> int:
        """Control steps over every run."""
        return sum(r.scenario.n_steps for r in self.runs)

    @property
    def simulated_seconds(self) -> float:
        """Simulated time over every run, s."""
        return sum(r.scenario.duration for r in self.runs)

    def limited(self, limit: int | None) -> CampaignPlan:
        """A deterministic sample of ``limit`` runs that keeps every label in proportion.

        The runs are grouped by label (``healthy`` or the fault type). Label ``ℓ``
        with ``n_ℓ`` of the plan's ``N`` runs gets a quota ``q_ℓ`` of the ``limit``
        (largest remainders of ``limit n_ℓ / N``, then at least one run per label,
        taken from the largest quota, while ``limit`` holds one per label; with
        fewer, one run of each of the first labels in plan order),
        taken evenly spaced through the label's runs in plan order (run
        ``floor((i + 1/2) n_ℓ / q_ℓ)`` of the label, ``i < q_ℓ``), so that sizes,
        joints and onsets stay spread. The sample keeps plan order and ids, so a
        limited campaign resumes into the same runs. ``None`` (or a limit of the
        plan's size or more) keeps every run.
        """
        if limit is None:
            return self
        if limit < 1:
            raise ConfigError(f"--limit must be >= 1, got {limit}", key="limit")
        if limit >= len(self.runs):
            return self
        groups: dict[str, list[int]] = {}
        for i, r in enumerate(self.runs):
            groups.setdefault(r.facts["label"], []).append(i)
        labels = list(groups)  # first appearance in plan order
        n = len(self.runs)
        if limit < len(labels):
            quota = dict.fromkeys(labels[:limit], 1)
        else:
            # largest remainders of limit n_l / N, then at least one per label (taken from
            # the label with the largest quota)
            share = {lb: limit * len(groups[lb]) / n for lb in labels}
            quota = {lb: int(share[lb]) for lb in labels}
            order = sorted(labels, key=lambda lb: (int(share[lb]) - share[lb], labels.index(lb)))
            for lb in order[: limit - sum(quota.values())]:
                quota[lb] += 1
            for lb in labels:
                if quota[lb] == 0:
                    quota[lb] = 1
                    quota[max(labels, key=lambda x: (quota[x], -labels.index(x)))] -= 1
        keep: list[int] = []
        for lb, q in quota.items():
            idx = groups[lb]
            keep += [idx[int((k + 0.5) * len(idx) / q)] for k in range(q)]
        return dataclasses.replace(self, runs=tuple(self.runs[i] for i in sorted(keep)))

    def counts(self) -> dict[str, int]:
        """Runs per label (``healthy`` or the fault type)."""
        return dict(Counter(r.facts["label"] for r in self.runs))


def budget_text(plan: CampaignPlan) -> str | None:
    """Why the plan's healthy runs cannot show its false-alarm target, or ``None``.

    The target is the base scenario's ``diagnosis.false_alarms_per_hour``; the
    time is that of the runs labelled ``healthy`` (see
    :func:`fdi.detect.rates.budget_warning`). ``None`` without a diagnosis.
    """
    from fdi.detect.rates import budget_warning
    from fdi.sim.prepare import diagnosis_enabled

    if not diagnosis_enabled(plan.base):
        return None
    return budget_warning(
        plan.base.diagnosis.false_alarms_per_hour,
        plan.counts().get("healthy", 0),
        plan.base.duration,
        what=f"campaign {plan.spec.name}: its healthy runs",
    )


def make_plan(spec: CampaignSpec) -> CampaignPlan:
    """Expand a campaign into runs and check every scenario and fault.

    Raises:
        ConfigError: On a base scenario, override, controller, joint, size or
            fault that is invalid, naming the spec file and key path.
    """
    source = spec.source or spec.name
    base = _base_scenario(spec, source).pin_arm()  # every run is the base's physical arm
    opts = base.robot_options
    robot = Robot.load(base.robot, ee_frame=opts.tool_frame, locked=opts.locked_map)
    kinds = _controllers(spec, base, source)
    # (scenario, facts, changes, seed identity) of every run; the seeds are made at once
    pending: list[tuple[Scenario, dict[str, Any], dict[str, Any], str]] = []

    def add(scenario: Scenario, facts: dict[str, Any], identity: str, **changes: Any) -> None:
        pending.append((scenario, facts, changes, identity))

    book = SeedBook(spec.seed)  # every run its own noise draw (fdi.campaign.seeds)
    families: dict[str | None, MotionFamily | None] = dict(spec.families or {None: None})
    for family, motion in families.items():
        grid = spec.faults if motion is None or motion.faults is None else motion.faults
        nominal = spec.nominal if motion is None or motion.nominal is None else motion.nominal
        moved = base if motion is None else family_scenario(base, family, motion, source)
        for kind in kinds:
            variant = moved.replace(controller=dataclasses.replace(moved.controller, kind=kind))
            for r in range(nominal.runs):
                ident = book.identity(kind.value, "nominal", "", r, family=family or "")
                add(variant, _facts("nominal", kind, *_NONE, family), ident)
            if grid is not None:
                sizer = Sizer(variant, robot)
                for fault, level, sjoint, r in _fault_draws(spec, grid, robot, sizer):
                    text = format_fault(fault)
                    ident = book.identity(kind.value, "fault", text, r, family=family or "")
                    facts = _facts("fault", kind, fault, level, sjoint, family, text, robot=robot)
                    add(variant, facts, ident, faults=(fault,))
        if motion is not None:
            _check_reference(moved, robot, source, f"family {family}'s")
    runs: list[PlannedRun] = []
    seeds = run_seeds(spec.seed, [p[3] for p in pending])
    for i, ((scenario, facts, changes, _), seed) in enumerate(zip(pending, seeds, strict=True)):
        facts["seed"] = seed
        run_id = f"{i:05d}-{facts.pop('what')}"
        facts = {"campaign": spec.name, "index": i, "run_id": run_id, **facts}
        made = scenario.replace(name=run_id, seed=seed, **changes)
        runs.append(PlannedRun(i, run_id, made, facts))
    if not runs:
        raise ConfigError("the campaign holds no run", key="faults", source=source)
    _check_seeds(runs, source)
    _warn_sensor_sizes(runs, base, source)
    test = np.random.default_rng(spec.split.seed).random(len(runs)) < spec.split.test_fraction
    for run, is_test in zip(runs, test, strict=True):
        run.facts["split"] = "test" if is_test else "train"
    _check_faults(runs, robot, source)
    _check_reference(base, robot, source)
    fit = fit_scenario(spec, base, source) if spec.fit or spec.families else None
    if fit is not None:
        _check_reference(fit, robot, source, "fitting scenario's")
    return CampaignPlan(spec, base, tuple(runs), spec.digest(base.to_dict()), fit)


def _warn_sensor_sizes(runs: list[PlannedRun], base: Scenario, source: str) -> None:
    """Warn once about sensor faults above the sanity bound, in σ of the measurement noise."""
    from fdi.faults.sizing import SENSOR_SANITY_NOISE, sensor_noise_multiple

    worst: tuple[float, str] | None = None
    count = 0
    for r in runs:
        for f in r.scenario.faults:
            size = getattr(f, "size", None)
            if size is None:
                continue
            k = sensor_noise_multiple(f.type, size, base.sensors)
            if k is not None and k > SENSOR_SANITY_NOISE:
                count += 1
                if worst is None or k > worst[0]:
                    worst = (k, r.run_id)
    if worst is not None:
        warnings.warn(
            f"{source}: {count} sensor fault(s) above {SENSOR_SANITY_NOISE:g} σ of the "
            f"measurement noise (largest {worst[0]:,.0f} σ, run {worst[1]}); size sensor "
            "faults in noise σ (faults.sensor_unit = 'noise')",
            UserWarning,
            stacklevel=3,
        )


def _check_seeds(runs: list[PlannedRun], source: str) -> None:
    """Refuse a plan in which two runs share a noise seed (their trials would be one)."""
    first: dict[int, str] = {}
    for r in runs:
        other = first.setdefault(r.scenario.seed, r.run_id)
        if other != r.run_id:
            raise ConfigError(
                f"runs {other} and {r.run_id} share the noise seed {r.scenario.seed}; "
                "give another campaign seed",
                key="seed",
                source=source,
            )


def _base_scenario(spec: CampaignSpec, source: str) -> Scenario:
    if not spec.scenario:
        base = _derived_base(spec, source)
    else:
        base = campaign_scenario(spec, spec.scenario, "scenario", source)
    data = base.to_dict()
    # a derived base already has the campaign's robot, duration and dt
    for key in ("robot", "duration", "dt") if spec.scenario else ():
        if getattr(spec, key) is not None:
            data[key] = getattr(spec, key)
    data = with_tables(data, spec, ("trajectory", "controller", "sensors", "plant", "diagnosis"))
    data["faults"] = []
    data["name"] = spec.name
    return Scenario.from_dict(data, source=source)


def _derived_base(spec: CampaignSpec, source: str) -> Scenario:
    """The scenario derived from the campaign's robot, over the campaign's duration and dt."""
    robot = spec.robot or ""
    local = spec.base_dir / robot
    target = str(local) if robot.endswith(".urdf") and local.is_file() else robot
    given = {k: getattr(spec, k) for k in ("duration", "dt") if getattr(spec, k) is not None}
    try:
        return Scenario.for_robot(target, **given)
    except FdiError as e:
        raise ConfigError(f"robot: {e}", key="robot", source=source) from e


def _controllers(spec: CampaignSpec, base: Scenario, source: str) -> list[ControllerKind]:
    if not spec.controllers:
        return [base.controller.kind]
    kinds = []
    for i, name in enumerate(spec.controllers):
        try:
            kinds.append(ControllerKind(name))
        except ValueError as e:
            raise ConfigError(
                f"unknown controller {name!r}; valid: {', '.join(k.value for k in ControllerKind)}",
                key=f"controllers[{i}]",
                source=source,
            ) from e
    return kinds


def _facts(
    kind: str,
    controller: ControllerKind,
    fault: FaultSpec | None,
    level: tuple[SizeUnit, float] | None,
    sizing_joint: int | None,
    family: str | None = None,
    text: str | None = None,
    *,
    robot: Robot | None = None,
) -> dict[str, Any]:
    prefix = "" if family is None else f"{family}-"
    where_from = {} if family is None else {"family": family}
    if fault is None:
        return {
            "what": f"{prefix}nominal",
            "kind": kind,
            "controller": controller.value,
            "seed": 0,
            "label": "healthy",
            "fault": None,
            **where_from,
        }
    joint = fault.joint if isinstance(fault.joint, int) else sizing_joint
    tag = "" if level is None else f"-{_tag(*level)}"
    where = f"-j{joint}" if joint is not None else ""
    unit = None if level is None else level[0]
    return {
        "what": f"{prefix}{fault.type}{where}{tag}",
        "kind": kind,
        "controller": controller.value,
        "seed": 0,
        "label": fault.type,
        "fault": {
            "type": fault.type,
            "class": fault.fault_class.value,
            "code": fault.code,
            "joint": _joint_name(robot, joint),
            "size": getattr(fault, _size_key(fault.type)),
            "size_fraction": level[1] if unit is SizeUnit.FRACTION and level else None,
            "size_unit": None if unit is None else unit.value,
            "size_level": None if level is None else level[1],
            "onset_s": fault.t,
            "duration_s": fault.duration,
            "spec": format_fault(fault) if text is None else text,
        },
        **where_from,
    }


def _tag(unit: SizeUnit, value: float) -> str:
    """The size part of a run id: ``5pct``, ``2p5sigma`` or ``0p01`` (``m`` for a minus)."""
    if unit is SizeUnit.FRACTION:
        text = f"{value * 100:.4g}pct"
    elif unit is SizeUnit.SIGMA:
        text = f"{value:.3g}sigma"
    elif unit is SizeUnit.NOISE:
        text = f"{value:.3g}sd"
    else:
        text = f"{value:.4g}"
    return text.replace(".", "p").replace("-", "m").replace("+", "")


def _fault_draws(
    spec: CampaignSpec, grid: FaultGrid, robot: Robot, sizer: Sizer
) -> Iterator[tuple[FaultSpec, tuple[SizeUnit, float] | None, int | None, int]]:
    """(fault, (unit, size in it), sizing joint, repeat or draw index) of every faulty run."""
    base = sizer.base
    types = grid.fault_types()
    joints = grid.joints or tuple(range(1, robot.nv + 1))
    for i, j in enumerate(joints):
        if j > robot.nv:
            raise ConfigError(
                f"joint {j} does not exist on {robot.name!r}; valid: 1..{robot.nv}",
                key=f"faults.joints[{i}]",
                source=spec.source,
            )
    tool_joint = tool_joint_of(robot)

    def cells(ft: str) -> list[tuple[int | None, tuple[SizeUnit, float] | None]]:
        js: tuple[int | None, ...] = (None,) if fault_kind(ft).target != "joint" else joints
        unit, values = grid.size_axis(ft)
        sizes: list[Any] = [None] if fault_kind(ft).size is None else [(unit, v) for v in values]
        return list(itertools.product(js, sizes))

    made: dict[tuple[Any, ...], tuple[FaultSpec, Any, int]] = {}

    def make(
        ft: str, joint: int | None, level: tuple[SizeUnit, float] | None, onset: float
    ) -> tuple:
        # a cell's fault is parsed and sized once; its other onsets are copies
        t = _on_grid(onset, base.dt)
        cell = made.get((ft, joint, level))
        if cell is not None:
            fault = cell[0] if cell[0].t == t else dataclasses.replace(cell[0], t=t)
            return fault, cell[1], cell[2]
        made[(ft, joint, level)] = cell = build(ft, joint, level, onset)
        return cell

    def build(
        ft: str, joint: int | None, level: tuple[SizeUnit, float] | None, onset: float
    ) -> tuple:
        target = fault_kind(ft).target
        sjoint = tool_joint if target == "link" else (1 if joint is None else joint)
        table: dict[str, Any] = {"type": ft, "t": _on_grid(onset, base.dt)}
        if grid.duration is not None:
            table["duration"] = grid.duration
        table.update(fault_kind(ft).grid)
        table.update(grid.type_options(ft))
        if joint is not None:
            table["joint"] = joint
        if level is not None:
            try:
                size = sizer.natural(ft, level[0], level[1], sjoint)
            except ConfigError as e:
                raise ConfigError(e.detail, key=e.key, source=spec.source) from e
            if size is not None:
                # 12 significant digits: 0.05 x 90.59 is 4.5295, not 4.5295000000000005
                table[_size_key(ft)] = float(f"{size:.12g}")
        key = f"faults.options.{ft}" if grid.options else "faults"
        return fault_from_dict(table, key=key, source=spec.source), level, sjoint

    if spec.sampling.mode is SamplingMode.GRID:
        for ft in types:
            for (joint, level), onset in itertools.product(cells(ft), grid.onset_times()):
                fault, lvl, sjoint = make(ft, joint, level, onset)
                for r in range(grid.repeats):
                    yield fault, lvl, sjoint, r
        return
    rng = np.random.default_rng(spec.sampling.seed)
    per_type = {ft: cells(ft) for ft in types}
    lo, hi = grid.onset
    for draw in range(spec.sampling.count):
        ft = types[int(rng.integers(len(types)))]
        joint, level = per_type[ft][int(rng.integers(len(per_type[ft])))]
        onset = float(rng.uniform(lo, hi))
        fault, lvl, sjoint = make(ft, joint, level, onset)
        yield fault, lvl, sjoint, draw


def _size_key(ft: str) -> str:
    """The key a relative size sets (``size``, or ``viscous`` for friction)."""
    rule = fault_kind(ft).size
    return "size" if rule is None else rule.key


def _joint_name(robot: Robot | None, joint: int | str | None) -> int | str | None:
    """A fault's joint in the run's facts: its URDF name (``joint`` from 1, or a name)."""
    if joint is None or isinstance(joint, str) or robot is None:
        return joint
    return robot.joint_names[int(joint) - 1]


def _on_grid(t: float, dt: float) -> float:
    """``t`` rounded to the control grid (so that ids and windows do not depend on float noise)."""
    return round(round(t / dt) * dt, 9)


def _check_faults(runs: list[PlannedRun], robot: Robot, source: str) -> None:
    seen: set[tuple[Any, ...]] = set()
    for r in runs:
        s = r.scenario
        if not s.faults:
            continue
        key = (s.faults, s.duration, s.dt)
        if key in seen:
            continue
        seen.add(key)
        try:
            validate_faults(s.faults, robot, duration=s.duration, dt=s.dt, source=source)
        except ConfigError as e:
            raise ConfigError(f"run {r.run_id}: {e.detail}", key=e.key, source=source) from e


def _check_reference(
    base: Scenario, robot: Robot, source: str, what: str = "base scenario's"
) -> None:
    """Plan the base reference once (every run shares it): its errors before any run."""
    from fdi.sim.plan import plan_reference

    try:
        plan_reference(base, robot)
    except FdiError as e:
        raise ConfigError(f"the {what} reference: {e}", source=source) from e
