"""Names of the four driven joints and their order in every array of the twin."""

from __future__ import annotations

from typing import Literal

from upes_twin.errors import ConfigError

SIDES = ("left", "right")
KINDS = ("shoulder", "elbow")
#: Order of the driven joints in every per-joint array (voltages, forces, pressures).
JOINTS: tuple[str, ...] = tuple(f"{side}_{kind}" for side in SIDES for kind in KINDS)

JointKind = Literal["shoulder", "elbow"]


def joint_index(name: str) -> int:
    """Index of a driven joint in per-joint arrays; ConfigError on an unknown name."""
    try:
        return JOINTS.index(name)
    except ValueError:
        raise ConfigError(f"unknown joint {name!r}; allowed: {', '.join(JOINTS)}") from None


def joint_kind(name: str) -> JointKind:
    """'shoulder' or 'elbow' for a driven joint name."""
    joint_index(name)
    return name.split("_", 1)[1]  # type: ignore[return-value]
