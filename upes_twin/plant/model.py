"""The MuJoCo model of the UPES: loads a scene, fits it to a wearer and a load, indexes it.

``models/upes/*.xml`` hold the default wearer (1.75 m, 70 kg) with empty hands; ``build_model``
loads a scene with ``mujoco.MjSpec``, rescales segment lengths, masses and inertias to the wearer
(Winter 2009 via :mod:`upes_twin.wearer.anthropometry`), puts the load in both hands and compiles.
Device numbers (pulleys, PMAs, link masses) are fixed; ``models/upes/README.md`` sources them.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from functools import cache, lru_cache

import mujoco
import numpy as np

from upes_twin.errors import ConfigError
from upes_twin.joints import JOINTS, SIDES
from upes_twin.plant.load import Load
from upes_twin.plant.pma import PmaParams
from upes_twin.resources import model_dir
from upes_twin.wearer.anthropometry import (
    HIP_WIDTH_FRACTION,
    Segment,
    Wearer,
    hip_height_m,
    segments,
    shoulder_height_m,
    shoulder_width_m,
)

#: The wearer the XML files are written for (1.75 m, 70 kg).
DEFAULT_WEARER = Wearer()

#: Nominal (uncontracted) PMA lengths [m]: FESTO DMSP-20-310N (shoulder), DMSP-20-400N (elbow);
#: one source with the drive train's PmaParams (paper Table 2).
PMA_REST_LENGTH_M = {"shoulder": PmaParams().shoulder_length_m, "elbow": PmaParams().elbow_length_m}
#: Exoskeleton link masses [kg]: estimates for aluminium links with pulley, spring and bearings.
EXO_LINK_MASS_KG = {"upper_arm": 0.5, "forearm": 0.4}
#: Exoskeleton link inertia about its own long axis [kg m^2] (estimate; never excited here).
EXO_LINK_AXIAL_INERTIA_KG_M2 = 1e-4
#: Elbow Bowden sheath exit on the upper-arm link: height above the elbow hinge [m], in front [m].
SHEATH_EXIT_ABOVE_ELBOW_M = 0.08
SHEATH_EXIT_FORWARD_M = 0.03
#: Density used only to size the wearer's segment capsules for drawing [kg/m^3] (estimate).
LIMB_DENSITY_KG_M3 = 1100.0
#: Hand box half breadth and half thickness as fractions of the hand length (estimates, drawing).
HAND_HALF_BREADTH_FRACTION = 0.235
HAND_HALF_THICKNESS_FRACTION = 0.08
#: The held tube (drawn and used for the load's inertia): radius [m], length [m] (estimates).
TUBE_RADIUS_M = 0.025
TUBE_LENGTH_M = 0.30
#: Sizes of the exo link bars that stay fixed when the links telescope [m].
_LINK_HALF_DEPTH_M = 0.015
_LINK_HALF_THICKNESS_M = 0.004
_TORSO_HALF_DEPTH_M = 0.09


@dataclass(frozen=True, eq=False)
class ModelIndex:
    """Addresses of the four driven joints in a compiled model, in the order of ``JOINTS``."""

    qpos_adr: np.ndarray  #: index into ``d.qpos`` (int)
    dof_adr: np.ndarray  #: index into ``d.qvel``, ``d.qfrc_*`` (int)
    tendon_id: np.ndarray  #: the joint's cable (int)
    pma_actuator_id: np.ndarray  #: the PMA on that cable; ctrl = gauge pressure [Pa] (int)
    wearer_actuator_id: np.ndarray  #: the wearer's posture servo; ctrl = target angle [rad] (int)
    wearer_ff_actuator_id: np.ndarray  #: the wearer's feedforward torque; ctrl [N m] (int)
    pma_rest_length_m: np.ndarray  #: PMA length at 0 % contraction [m]
    pulley_radius_m: np.ndarray  #: the joint's pulley = the cable's moment arm [m]
    cable_length_at_rest_m: np.ndarray  #: cable (tendon) length at joint angle 0, home key [m]

    def pma_contraction(self, data: mujoco.MjData) -> np.ndarray:
        """PMA contraction eps [-] (0 at the rest angle, positive when the joint flexes)."""
        length = data.ten_length[self.tendon_id]
        return (self.cable_length_at_rest_m - length) / self.pma_rest_length_m


@cache
def _pulley_radius_m() -> float:
    """The pulley radius of arm.xml's ``pulley`` class [m]."""
    spec = mujoco.MjSpec.from_file(str(model_dir() / "arm.xml"))
    return float(spec.find_default("pulley").geom.size[0])


def __getattr__(name: str) -> float:
    """``PULLEY_RADIUS_M``: the pulley radius = cable moment arm [m] (paper, Sec. 2), read from
    the MJCF on first use for code without a compiled model; with one, read
    :attr:`ModelIndex.pulley_radius_m`."""
    if name == "PULLEY_RADIUS_M":
        return _pulley_radius_m()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def available_scenes() -> list[str]:
    """Names of the bundled scenes (``models/upes/scene*.xml`` without the suffix), sorted."""
    return sorted(p.stem for p in model_dir().glob("scene*.xml"))


def build_spec(
    wearer: Wearer = DEFAULT_WEARER, load: Load | None = None, scene: str = "scene"
) -> mujoco.MjSpec:
    """The uncompiled spec of ``scene`` fitted to ``wearer`` and ``load``.

    ``load=None`` takes the scene's own load (its ``load_mass_kg`` and ``load_lh_m`` numerics;
    none: empty hands).
    """
    scenes = available_scenes()
    if scene not in scenes:
        raise ConfigError(f"unknown scene {scene!r}; allowed: {', '.join(scenes)}")
    spec = mujoco.MjSpec.from_file(str(model_dir() / f"{scene}.xml"))
    if load is None:
        load = _scene_load(spec)
    _fit_wearer(spec, wearer)
    _set_load(spec, wearer, load)
    return spec


def build_model(
    wearer: Wearer = DEFAULT_WEARER, load: Load | None = None, scene: str = "scene"
) -> tuple[mujoco.MjModel, ModelIndex]:
    """Compiled model of ``scene`` for ``wearer`` holding ``load`` in each hand, and its index.

    ``load=None`` takes the scene's own load (``scene_load_4kg``: 4 kg; ``scene``: none).
    Unknown scene: ConfigError naming the allowed ones. Each call returns a model of its own (a
    copy of the one compiled for the same wearer, load and scene before, if any: a batch's runs
    share their model, and parsing and compiling it cost about 2.5 ms a run).
    """
    loaded = None if load is None else load.model_dump_json()
    model, index = _compiled(wearer.model_dump_json(), loaded, scene)
    return copy.copy(model), index


@lru_cache(maxsize=8)
def _compiled(
    wearer_json: str, load_json: str | None, scene: str
) -> tuple[mujoco.MjModel, ModelIndex]:
    """The compiled model of :func:`build_model` and its index (read-only arrays, shared)."""
    wearer = Wearer.model_validate_json(wearer_json)
    load = None if load_json is None else Load.model_validate_json(load_json)
    model = build_spec(wearer, load, scene).compile()
    return model, _index(model)


def _scene_load(spec: mujoco.MjSpec) -> Load:
    values = {}
    for field, name in (("mass_kg", "load_mass_kg"), ("lh_m", "load_lh_m")):
        numeric = spec.numeric(name)
        if numeric is not None:
            values[field] = float(numeric.data[0])
    return Load(**values)


def _fit_wearer(spec: mujoco.MjSpec, w: Wearer) -> None:
    seg = segments(w)
    upper, forearm, hand, forearm_hand = (
        seg["upper_arm"],
        seg["forearm"],
        seg["hand"],
        seg["forearm_hand"],
    )
    l1, lf, lhand = upper.length_m, forearm.length_m, hand.length_m
    half_width = shoulder_width_m(w) / 2

    spec.body("back_frame").pos = [0.0, 0.0, shoulder_height_m(w)]
    torso = spec.geom("torso")
    torso_half_height = (shoulder_height_m(w) - hip_height_m(w)) / 2
    torso.size = [_TORSO_HALF_DEPTH_M, HIP_WIDTH_FRACTION * w.height_m / 2, torso_half_height]
    torso.pos = [0.0, 0.0, -torso_half_height]
    plate = spec.geom("back_plate")
    plate.size = [plate.size[0], half_width, plate.size[2]]

    r_upper = _capsule_radius(upper.mass_kg, l1)
    r_forearm = _capsule_radius(forearm.mass_kg, lf)
    for side, sign in zip(SIDES, (1.0, -1.0), strict=True):
        p = f"{side}_"
        spec.frame(f"{p}shoulder_frame").pos = [0.0, sign * half_width, 0.0]

        _set_exo_link(spec.body(f"{p}upper_arm"), EXO_LINK_MASS_KG["upper_arm"], l1)
        _set_bar(spec.geom(f"{p}upper_arm_link"), l1)
        spec.site(f"{p}elbow_sheath_exit").pos = [
            SHEATH_EXIT_FORWARD_M,
            0.0,
            -l1 + SHEATH_EXIT_ABOVE_ELBOW_M,
        ]
        _set_segment(spec.body(f"{p}wearer_upper_arm"), upper, r_upper)
        skin = spec.geom(f"{p}wearer_upper_arm_skin")
        skin.size = [r_upper, l1 / 2, 0.0]
        skin.pos = [0.0, 0.0, -l1 / 2]

        spec.body(f"{p}forearm").pos = [0.0, 0.0, -l1]
        _set_exo_link(spec.body(f"{p}forearm"), EXO_LINK_MASS_KG["forearm"], lf)
        _set_bar(spec.geom(f"{p}forearm_link"), lf)
        _set_segment(spec.body(f"{p}wearer_forearm_hand"), forearm_hand, r_forearm)
        skin = spec.geom(f"{p}wearer_forearm_skin")
        skin.size = [r_forearm, lf / 2, 0.0]
        skin.pos = [0.0, 0.0, -lf / 2]
        palm = spec.geom(f"{p}wearer_hand_skin")
        palm.size = [
            HAND_HALF_BREADTH_FRACTION * lhand,
            HAND_HALF_THICKNESS_FRACTION * lhand,
            lhand / 2,
        ]
        palm.pos = [0.0, 0.0, -(lf + lhand / 2)]


def _set_load(spec: mujoco.MjSpec, w: Wearer, load: Load) -> None:
    lf = segments(w)["forearm"].length_m
    m, r, length = load.mass_kg, TUBE_RADIUS_M, TUBE_LENGTH_M
    # Thin-walled tube along y (the fist's grip axis): m r^2 about its axis, m (r^2/2 + l^2/12)
    # about the transverse axes.
    transverse = m * (r**2 / 2 + length**2 / 12)
    for side in SIDES:
        body = spec.body(f"{side}_load")
        body.pos = [0.0, 0.0, -(lf + load.lh_m)]
        if m <= 0:
            continue
        body.explicitinertial = True
        body.mass = m
        body.ipos = [0.0, 0.0, 0.0]
        body.inertia = [transverse, m * r**2, transverse]
        body.add_geom(
            name=f"{side}_load_tube",
            type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[r, length / 2, 0.0],
            quat=[np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0],  # cylinder axis z -> y
            contype=0,
            conaffinity=0,
            group=2,
            density=0.0,
            rgba=[0.45, 0.45, 0.5, 1.0],
        )
    for name, value in (("load_mass_kg", m), ("load_lh_m", load.lh_m)):
        numeric = spec.numeric(name) or spec.add_numeric(name=name, size=1)
        numeric.data = [value]


def _capsule_radius(mass_kg: float, length_m: float) -> float:
    """Radius [m] of a cylinder of the segment's mass and length at LIMB_DENSITY_KG_M3."""
    return float(np.sqrt(mass_kg / (LIMB_DENSITY_KG_M3 * np.pi * length_m)))


def _set_exo_link(body: mujoco.MjsBody, mass_kg: float, length_m: float) -> None:
    """A uniform bar from the hinge down to the next joint: COM at mid-length."""
    transverse = mass_kg * length_m**2 / 12
    body.mass = mass_kg
    body.ipos = [0.0, 0.0, -length_m / 2]
    body.inertia = [transverse, transverse, EXO_LINK_AXIAL_INERTIA_KG_M2]


def _set_bar(geom: mujoco.MjsGeom, length_m: float) -> None:
    geom.size = [_LINK_HALF_DEPTH_M, _LINK_HALF_THICKNESS_M, length_m / 2]
    geom.pos = [0.0, 0.0, -length_m / 2]


def _set_segment(body: mujoco.MjsBody, seg: Segment, radius_m: float) -> None:
    """Wearer segment along -z: Winter's transverse inertia, a cylinder's about the long axis."""
    transverse = seg.inertia_kg_m2
    body.mass = seg.mass_kg
    body.ipos = [0.0, 0.0, -seg.com_m]
    body.inertia = [transverse, transverse, 0.5 * seg.mass_kg * radius_m**2]


def _index(model: mujoco.MjModel) -> ModelIndex:
    def ids(kind: mujoco.mjtObj, suffix: str) -> np.ndarray:
        out = np.array([mujoco.mj_name2id(model, kind, j + suffix) for j in JOINTS], dtype=int)
        if (out < 0).any():
            missing = [j + suffix for j, i in zip(JOINTS, out, strict=True) if i < 0]
            raise ConfigError(f"model lacks {', '.join(missing)}")
        out.setflags(write=False)
        return out

    joint_id = ids(mujoco.mjtObj.mjOBJ_JOINT, "")
    tendon_id = ids(mujoco.mjtObj.mjOBJ_TENDON, "_cable")
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    if key >= 0:
        mujoco.mj_resetDataKeyframe(model, data, key)
    qpos_adr = model.jnt_qposadr[joint_id].astype(int)
    data.qpos[qpos_adr] = 0.0
    mujoco.mj_forward(model, data)
    rest = np.array([PMA_REST_LENGTH_M[j.split("_", 1)[1]] for j in JOINTS])
    arrays = {
        "qpos_adr": qpos_adr,
        "dof_adr": model.jnt_dofadr[joint_id].astype(int),
        "tendon_id": tendon_id,
        "pma_actuator_id": ids(mujoco.mjtObj.mjOBJ_ACTUATOR, "_pma"),
        "wearer_actuator_id": ids(mujoco.mjtObj.mjOBJ_ACTUATOR, "_wearer"),
        "wearer_ff_actuator_id": ids(mujoco.mjtObj.mjOBJ_ACTUATOR, "_wearer_ff"),
        "pma_rest_length_m": rest,
        "pulley_radius_m": model.geom_size[ids(mujoco.mjtObj.mjOBJ_GEOM, "_pulley"), 0],
        "cable_length_at_rest_m": data.ten_length[tendon_id].copy(),
    }
    for value in arrays.values():
        value.setflags(write=False)
    return ModelIndex(**arrays)
