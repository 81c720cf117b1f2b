"""The error identification raises on unusable data."""

from __future__ import annotations

from fdi.errors import FdiError

__all__ = ["IdentificationError"]


class IdentificationError(FdiError, ValueError):
    """Runs that cannot identify a model: another robot, too few usable samples, no excitation."""
