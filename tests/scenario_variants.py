"""Variants of the bundled scenarios that tests share."""
from __future__ import annotations

from simulation.case import former_default

__all__ = ["former_default"]
