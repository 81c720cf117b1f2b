"""Checks of a campaign's count options (workers, limit, batch sizes), made before any file."""

from __future__ import annotations

from fdi.errors import ConfigError

__all__ = ["check_count"]


def check_count(value: int | None, key: str, source: str = "") -> None:
    """Refuse a count option below 1 (``None`` stands for its default).

    Args:
        value: The option's value.
        key: The option's name as the user gave it (``--workers`` or ``workers``).
        source: Where it came from (e.g. ``"command line"``).

    Raises:
        ConfigError: Naming the option, its value and what would be valid.
    """
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
        raise ConfigError(
            f"must be a whole number >= 1 (or left out for the default), got {value!r}",
            key=key,
            source=source,
        )
