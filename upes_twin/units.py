"""Unit conversions used across the package (one definition each)."""

from __future__ import annotations

#: Pascal per bar [Pa/bar] (SI: 1 bar = 1e5 Pa exactly). Pressures are Pa in the per-sample
#: arithmetic and bar in parameter files and outputs.
PA_PER_BAR = 1e5
