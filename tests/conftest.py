"""Shared test set-up: the calibration cache lives in a temporary folder of the session."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest


@pytest.fixture(autouse=True, scope="session")
def _calibration_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Point ``FDI_CACHE_DIR`` at a session folder (never the user's cache)."""
    old = os.environ.get("FDI_CACHE_DIR")
    os.environ["FDI_CACHE_DIR"] = str(tmp_path_factory.mktemp("fdi-cache"))
    yield
    if old is None:
        os.environ.pop("FDI_CACHE_DIR", None)
    else:
        os.environ["FDI_CACHE_DIR"] = old
