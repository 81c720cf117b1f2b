"""Whether a campaign's fault-free runs can show its false-alarm target."""

from __future__ import annotations

from fdi.campaign.plan import CampaignPlan
from fdi.detect.rates import budget_warning
from fdi.sim.prepare import diagnosis_enabled

__all__ = ["budget_text"]


def budget_text(plan: CampaignPlan) -> str | None:
    """Why the plan's healthy runs cannot show its false-alarm target, or ``None``.

    The target is the base scenario's ``diagnosis.false_alarms_per_hour``; the
    time is that of the runs labelled ``healthy`` (see
    :func:`fdi.detect.rates.budget_warning`). ``None`` without a diagnosis.
    """
    if not diagnosis_enabled(plan.base):
        return None
    healthy = sum(1 for r in plan.runs if r.facts.get("label") == "healthy")
    return budget_warning(
        plan.base.diagnosis.false_alarms_per_hour,
        healthy,
        plan.base.duration,
        what=f"campaign {plan.spec.name}: its healthy runs",
    )
