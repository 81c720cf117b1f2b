"""pin-fdi: model-based fault detection and isolation for URDF robot arms."""

from __future__ import annotations

from fdi.errors import FdiError

__version__ = "0.1.0"

__all__ = ["FdiError", "__version__"]
