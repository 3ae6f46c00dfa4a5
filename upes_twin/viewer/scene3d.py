"""The exoskeleton in 3D for Rerun: bodies replayed from a run's joint angles, PMAs, cables.

:class:`SceneLogger` takes an ``MjModel`` and the qpos address of each driven joint (JOINTS order)
and sends, column-wise only (the columns of all entities in one Arrow record batch that Rerun
splits into one chunk per entity, :func:`upes_twin.viewer.columns.make_chunks`):

- once, static: every visible geom (groups 0-2, as MuJoCo's viewer shows by default) as a Rerun
  primitive (``Boxes3D``, ``Capsules3D``, ``Cylinders3D``, ``Ellipsoids3D``, ``Mesh3D``) in its
  body's frame; the poses of bodies fixed to the world, and of bodies welded to a moving body
  relative to it;
- per frame: one ``Transform3D`` column per moving rigid group (a body with a joint; bodies
  welded to it, like the wearer's segment on the exo link, are its static children),
  replayed with ``mj_kinematics`` and ``mj_tendon`` (4 DOF, about 4 us a frame with the copies
  out; everything after that vectorised over all frames), the colour of each PMA from its
  pressure [bar], and each cable as a ``LineStrips3D`` column (``d.wrap_xpos`` between
  ``ten_wrapadr`` and ``ten_wrapnum``, the arc on a wrapped pulley drawn as the cable lies on
  it, not as MuJoCo's straight chord; all cables' arcs computed together).

Entity paths mirror the device. A moving body goes under the driven joint that moves it (the
nearest driven hinge up its chain), its side prefix dropped: ``/world/left/shoulder/upper_arm``,
``/world/left/elbow/forearm``, with welded bodies below it (``.../forearm/load``); a body fixed
to the world goes under its side or the root (``/world/back_frame``, ``/world/left/arm_mount``).
A geom named after a driven joint (``left_shoulder_pulley``, ``left_shoulder_pma_capsule``) goes
under that joint (``/world/left/shoulder/pulley``) with its own pose; the others under their body.
The cable of a joint is ``/world/<side>/<kind>/cable``. The joint groups themselves
(``/world/left/shoulder``) carry no transform, so every pose right below them is a world pose.

Why not ``rerun-loader-mjcf``: its paths are ``<prefix>/bodies/<body>`` and
``<prefix>/visual_geometries/<body>/<geom>``, it draws no tendons, colours whole bodies (a PMA is
one geom of the frame body) with one ``rr.log`` per change, logs primitives on the current time
instead of statically and skips untextured planes; the part we would use (batched body poses) is
ten lines here.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
import rerun as rr
from rerun.chunk import Chunk

from upes_twin.joints import JOINTS, SIDES
from upes_twin.plant.jit import kernel
from upes_twin.viewer.columns import (
    STRIPS,
    TIMELINE,
    EntityColumn,
    archetype_columns,
    log_static_columns,
    make_chunks,
    split_columns,
    strip_rows,
)

#: Pressure range of the PMA colour ramp [bar] (the regulator's 0-6 bar).
PRESSURE_RANGE_BAR = (0.0, 6.0)
#: Colour ramp of the PMA pressure, stops evenly spaced over PRESSURE_RANGE_BAR (RGB).
PRESSURE_RAMP_RGB = np.array(
    [(200, 200, 210), (254, 217, 118), (253, 141, 60), (227, 26, 28), (128, 0, 38)], dtype=float
)
#: Points per cable arc on a wrapped pulley (cylinder) or sphere.
ARC_POINTS = 16
#: Rows per chunk of a cable column. Rerun's loading of a chunk of line strips grows with the
#: square of its rows (`rerun rrd verify`: 4001 rows of 18 points 5.3 s, the same in 40 chunks
#: 0.19 s), so long runs are sent in equal blocks of about this many frames (10 s of the 3D view
#: at 25 Hz; at most 1.5 times as many: the 501 frames of 20 s go in two blocks, not three).
CABLE_ROWS_PER_CHUNK = 250
#: Visible geom groups (MuJoCo's viewer default shows groups 0, 1 and 2).
VISIBLE_GROUPS = (0, 1, 2)
#: Half thickness of a plane drawn as a flat box [m].
PLANE_HALF_THICKNESS_M = 0.0005

_G = mujoco.mjtGeom


def pressure_colors(pressure_bar: np.ndarray) -> np.ndarray:
    """RGBA colours (..., 4) uint8 of pressures [bar] on PRESSURE_RAMP_RGB, clipped to its range."""
    lo, hi = PRESSURE_RANGE_BAR
    x = np.clip((np.asarray(pressure_bar, dtype=float) - lo) / (hi - lo), 0.0, 1.0)
    stops = np.linspace(0.0, 1.0, len(PRESSURE_RAMP_RGB))
    rgb = np.stack([np.interp(x, stops, PRESSURE_RAMP_RGB[:, c]) for c in range(3)], axis=-1)
    out = np.full(x.shape + (4,), 255, dtype=np.uint8)
    out[..., :3] = np.round(rgb).astype(np.uint8)
    return out


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """MuJoCo quaternions (..., 4) w-first to Rerun's x-first."""
    return np.asarray(q)[..., [1, 2, 3, 0]]


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of w-first quaternions, broadcast over leading axes."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def _color_field(archetype: type) -> str:
    """The field holding an archetype's colour (a mesh has an albedo factor, not colours)."""
    return "albedo_factor" if archetype is rr.Mesh3D else "colors"


def _strip_side(name: str) -> str:
    for side in SIDES:
        if name.startswith(side + "_"):
            return name[len(side) + 1 :]
    return name


def _side_of(name: str) -> str | None:
    return next((s for s in SIDES if name.startswith(s + "_")), None)


@dataclass
class _Geom:
    gid: int
    path: str
    archetype: type  # the Rerun archetype class
    fields: dict  # static fields of the archetype, without colours for a PMA
    local: bool  # posed in its body's entity (static local pose) or with its own world pose
    moving: bool  # only for world-posed geoms: whether the pose changes
    pma_joint: int | None  # index in JOINTS when the colour shows that joint's pressure


class SceneLogger:
    """Logs an MjModel's geometry once and replays frames of driven joint angles.

    ``qpos_adr[j]`` is the qpos address of ``JOINTS[j]``. ``tendon_ids[j]`` (default: the tendon
    named ``<joint>_cable``) is that joint's cable, ``pma_geom_ids[j]`` (default: geoms named
    ``<joint>_...pma...``) its PMA, coloured by pressure; -1 for none.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        qpos_adr: Sequence[int],
        *,
        root: str = "/world",
        tendon_ids: Sequence[int] | None = None,
        pma_geom_ids: Sequence[int] | None = None,
    ) -> None:
        m = self.model = model
        self.data = mujoco.MjData(m)
        self.root = root.rstrip("/")
        self.qpos_adr = np.asarray(qpos_adr, dtype=int)
        if self.qpos_adr.shape != (len(JOINTS),):
            raise ValueError(f"qpos_adr: expected {len(JOINTS)} addresses (JOINTS order)")
        self._used: set[str] = set()
        jnt_joint = {
            int(np.flatnonzero(m.jnt_qposadr == a)[0]): j
            for j, a in enumerate(self.qpos_adr)
            if np.any(m.jnt_qposadr == a)
        }
        self._body_joint = [self._driving_joint(b, jnt_joint) for b in range(m.nbody)]
        self._body_path: list[str] = []
        for b in range(m.nbody):  # parents come first in MuJoCo's body order
            self._body_path.append(self._make_body_path(b))
        weld = m.body_weldid
        #: Roots of the moving rigid groups: the bodies given a Transform3D column. A body welded
        #: to one of them is a child entity with a static pose relative to it.
        self.moving_bodies = [b for b in range(1, m.nbody) if weld[b] == b]
        self.geoms = self._collect_geoms(pma_geom_ids)
        self.cables = self._collect_cables(tendon_ids)

    # -- entity paths ---------------------------------------------------------------------------
    def joint_path(self, j: int) -> str:
        """Entity path of a driven joint's group, e.g. ``/world/left/shoulder``."""
        side, kind = JOINTS[j].split("_", 1)
        return f"{self.root}/{side}/{kind}"

    def body_path(self, body: int | str) -> str:
        """Entity path of a body (by id or name)."""
        b = (
            body
            if isinstance(body, int)
            else mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        )
        return self._body_path[b]

    def _unique(self, path: str) -> str:
        out, i = path, 1
        while out in self._used:
            i += 1
            out = f"{path}_{i}"
        self._used.add(out)
        return out

    def _driving_joint(self, b: int, jnt_joint: dict[int, int]) -> int | None:
        m = self.model
        while b > 0:
            for jid in range(m.body_jntadr[b], m.body_jntadr[b] + m.body_jntnum[b]):
                if jid in jnt_joint:
                    return jnt_joint[jid]
            b = int(m.body_parentid[b])
        return None

    def _make_body_path(self, b: int) -> str:
        m = self.model
        if b == 0:
            return self._unique(f"{self.root}/ground")
        name = m.body(b).name or f"body_{b}"
        w = int(m.body_weldid[b])
        j = self._body_joint[b]
        if w not in (0, b):  # rigidly attached to a moving body: nest under it
            group = self._body_path[w]
        elif j is not None:
            group = self.joint_path(j)
        else:
            side = _side_of(name)
            group = f"{self.root}/{side}" if side else self.root
        return self._unique(f"{group}/{_strip_side(name)}")

    # -- geometry -------------------------------------------------------------------------------
    def _collect_geoms(self, pma_geom_ids: Sequence[int] | None) -> list[_Geom]:
        m = self.model
        pma = {}
        if pma_geom_ids is not None:
            pma = {int(g): j for j, g in enumerate(pma_geom_ids) if g >= 0}
        out = []
        for g in range(m.ngeom):
            if m.geom_group[g] not in VISIBLE_GROUPS:
                continue
            rgba = m.mat_rgba[m.geom_matid[g]] if m.geom_matid[g] >= 0 else m.geom_rgba[g]
            if rgba[3] <= 0:
                continue
            shape = self._shape(g)
            if shape is None:
                continue
            archetype, fields = shape
            name = m.geom(g).name
            joint = next((j for j, jn in enumerate(JOINTS) if name.startswith(jn + "_")), None)
            pma_joint = pma.get(g)
            if pma_geom_ids is None and joint is not None and "pma" in name[len(JOINTS[joint]) :]:
                pma_joint = joint
            if pma_joint is None:
                fields[_color_field(archetype)] = (np.asarray(rgba) * 255).round().astype(np.uint8)
            body = int(m.geom_bodyid[g])
            if joint is not None:
                path = self._unique(f"{self.joint_path(joint)}/{name[len(JOINTS[joint]) + 1 :]}")
                moving = bool(m.body_weldid[body] != 0)
                out.append(_Geom(g, path, archetype, fields, False, moving, pma_joint))
            else:
                label = _strip_side(name) if name else f"geom_{g}"
                path = self._unique(f"{self._body_path[body]}/{label}")
                out.append(_Geom(g, path, archetype, fields, True, False, pma_joint))
        return out

    def _shape(self, g: int) -> tuple[type, dict] | None:
        """The Rerun archetype and its fields for a geom, in the geom's own frame: the values of
        its one instance (a mesh: the whole mesh)."""
        m = self.model
        size = m.geom_size[g]
        solid = rr.components.FillMode.Solid
        match m.geom_type[g]:
            case _G.mjGEOM_BOX:
                return rr.Boxes3D, {"half_sizes": size, "fill_mode": solid}
            case _G.mjGEOM_SPHERE:
                return rr.Ellipsoids3D, {"half_sizes": [size[0]] * 3, "fill_mode": solid}
            case _G.mjGEOM_ELLIPSOID:
                return rr.Ellipsoids3D, {"half_sizes": size, "fill_mode": solid}
            case _G.mjGEOM_CAPSULE:
                # Rerun's capsule starts at the origin along +z; MuJoCo's is centred.
                return rr.Capsules3D, {
                    "lengths": 2 * size[1],
                    "radii": size[0],
                    "translations": [0.0, 0.0, -size[1]],
                    "fill_mode": solid,
                }
            case _G.mjGEOM_CYLINDER:
                return rr.Cylinders3D, {
                    "lengths": 2 * size[1],
                    "radii": size[0],
                    "fill_mode": solid,
                }
            case _G.mjGEOM_PLANE:
                extent = max(float(m.stat.extent), 1.0)
                half = [size[0] or extent, size[1] or extent, PLANE_HALF_THICKNESS_M]
                return rr.Boxes3D, {
                    "half_sizes": half,
                    "centers": [0, 0, -half[2]],
                    "fill_mode": solid,
                }
            case _G.mjGEOM_MESH:
                mid = int(m.geom_dataid[g])
                v0, nv = m.mesh_vertadr[mid], m.mesh_vertnum[mid]
                f0, nf = m.mesh_faceadr[mid], m.mesh_facenum[mid]
                return rr.Mesh3D, {
                    "vertex_positions": m.mesh_vert[v0 : v0 + nv],
                    "triangle_indices": m.mesh_face[f0 : f0 + nf],
                }
            case _:  # heightfields, SDFs: not in this device
                return None

    def _collect_cables(self, tendon_ids: Sequence[int] | None) -> list[tuple[int, str, int]]:
        """(tendon id, entity path, joint index or -1) of every spatial tendon drawn."""
        m = self.model
        by_joint = {}
        for j, name in enumerate(JOINTS):
            tid = (
                tendon_ids[j]
                if tendon_ids is not None
                else mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_TENDON, f"{name}_cable")
            )
            if tid >= 0:
                by_joint[int(tid)] = j
        out = []
        for t in range(m.ntendon):
            if m.tendon_num[t] == 0 or m.wrap_type[m.tendon_adr[t]] == mujoco.mjtWrap.mjWRAP_JOINT:
                continue  # fixed tendons have no path
            j = by_joint.get(t, -1)
            label = m.tendon(t).name or f"tendon_{t}"
            path = f"{self.joint_path(j)}/cable" if j >= 0 else f"{self.root}/tendons/{label}"
            out.append((t, self._unique(path), j))
        return out

    # -- logging --------------------------------------------------------------------------------
    def static_columns(self) -> list[EntityColumn]:
        """Geometry, the fixed bodies' poses and the cables' look: the static rows."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        mujoco.mj_kinematics(m, d)
        # Bodies not moving on their own: world poses, or poses relative to the moving root
        # they are welded to.
        body = np.array([b for b in range(1, m.nbody) if m.body_weldid[b] != b], dtype=int)
        root = m.body_weldid[body]
        pos, quat = d.xpos[body].copy(), d.xquat[body].copy()
        welded = root != 0
        inv = d.xquat[root[welded]] * np.array([1.0, -1.0, -1.0, -1.0])
        pos[welded] = _rotate(inv, pos[welded] - d.xpos[root[welded]])
        quat[welded] = quat_mul(inv, quat[welded])
        # Geoms in their body's frame, or (fixed ones) with their world pose.
        local = [g for g in self.geoms if g.local]
        fixed = [g for g in self.geoms if not g.local and not g.moving]
        lid, fid = [g.gid for g in local], [g.gid for g in fixed]
        paths = [self._body_path[b] for b in body] + [g.path for g in local + fixed]
        pos = np.concatenate([pos, m.geom_pos[lid], d.geom_xpos[fid]])
        fixed_quat = quat_mul(d.xquat[m.geom_bodyid[fid]], m.geom_quat[fid]).reshape(-1, 4)
        quat = np.concatenate([quat, m.geom_quat[lid], fixed_quat])
        cols = archetype_columns(self.root, rr.ViewCoordinates.RIGHT_HAND_Z_UP)
        if paths:
            poses = rr.Transform3D.columns(translation=pos, quaternion=wxyz_to_xyzw(quat))
            cols += split_columns(paths, poses)
        cols += self._geom_columns()
        if self.cables:
            tids = [t for t, _, _ in self.cables]
            look = rr.LineStrips3D.columns(
                radii=m.tendon_width[tids].astype(float),
                colors=(np.asarray(m.tendon_rgba[tids]) * 255).round().astype(np.uint8),
            )
            cols += split_columns([path for _, path, _ in self.cables], look)
        return cols

    def _geom_columns(self) -> list[EntityColumn]:
        """Every geom's shape and colour: one ``columns`` call per kind of shape (archetype and
        fields), each geom one row of one instance; a mesh (rows of any size) on its own."""
        kinds: dict[tuple[type, tuple[str, ...]], list[_Geom]] = {}
        cols = []
        for geom in self.geoms:
            if geom.archetype is rr.Mesh3D:
                cols += archetype_columns(geom.path, rr.Mesh3D.from_fields(**geom.fields))
            else:
                kinds.setdefault((geom.archetype, tuple(sorted(geom.fields))), []).append(geom)
        for (archetype, fields), geoms in kinds.items():
            values = {f: [g.fields[f] for g in geoms] for f in fields}
            cols += split_columns([g.path for g in geoms], archetype.columns(**values))
        return cols

    def log_static(self, rec: rr.RecordingStream) -> None:
        """Log :meth:`static_columns`, all static."""
        log_static_columns(rec, self.static_columns())

    def log_frames(
        self,
        rec: rr.RecordingStream,
        t: np.ndarray,
        angles: np.ndarray,
        pressure_bar: np.ndarray | None = None,
    ) -> None:
        """Replay frames: times [s] (n,), joint angles [rad] (n, 4), PMA pressures [bar] (n, 4).

        Each group of :meth:`frame_chunks` is sent as soon as it is built, so Rerun encodes it
        while the next is built.
        """
        for chunks in self.frame_chunks(t, angles, pressure_bar):
            rr.send_chunks(chunks, recording=rec)

    def frame_chunks(
        self, t: np.ndarray, angles: np.ndarray, pressure_bar: np.ndarray | None = None
    ) -> Iterator[list[Chunk]]:
        """The chunks :meth:`log_frames` sends, in groups as they are built: the poses and PMA
        colours, then each block of CABLE_ROWS_PER_CHUNK frames of the cables."""
        t = np.asarray(t, dtype=float)
        n = t.size
        if n == 0:
            return
        frames = self._replay(np.asarray(angles, dtype=float).reshape(n, len(JOINTS)))
        pressure = (
            np.zeros((n, len(JOINTS)))
            if pressure_bar is None
            else np.asarray(pressure_bar, dtype=float).reshape(n, -1)
        )
        cols = self._pose_columns(frames, n) + self._pma_columns(pressure, n)
        yield make_chunks(cols, rr.TimeColumn(TIMELINE, duration=t))
        yield from self._cable_chunks(t, frames)

    def _replay(self, angles: np.ndarray) -> _Frames:
        """MuJoCo's kinematics and tendon paths for each row of joint angles [rad] (n, 4).

        The only Python per frame: the angles in, ``mj_kinematics`` and ``mj_tendon``, whole-array
        copies out (about 4 us a frame). ``mj_comPos`` is left out: the tendon path needs only
        positions (the tendon Jacobian it feeds is not used here).
        """
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        live = [getattr(d, name) for name in _Frames.FIELDS]
        out = [np.empty((len(angles), *a.shape), a.dtype) for a in live]
        pairs = list(zip(out, live, strict=True))
        qpos, adr = d.qpos, _as_slice(self.qpos_adr)
        kinematics, tendon = mujoco.mj_kinematics, mujoco.mj_tendon
        for k, row in enumerate(angles):
            qpos[adr] = row
            kinematics(m, d)
            tendon(m, d)
            for dst, src in pairs:
                dst[k] = src
        return _Frames(*out)

    def _pose_columns(self, f: _Frames, n: int) -> list[EntityColumn]:
        """Transform3D columns of the moving bodies and of the geoms posed in the world."""
        m = self.model
        geoms = [g for g in self.geoms if not g.local and g.moving]
        paths = [self._body_path[b] for b in self.moving_bodies] + [g.path for g in geoms]
        if not paths:
            return []
        gid = [g.gid for g in geoms]
        bq, bp = f.xquat[:, m.geom_bodyid[gid]], f.xpos[:, m.geom_bodyid[gid]]
        bodies = self.moving_bodies
        pos = np.concatenate([f.xpos[:, bodies], bp + _rotate(bq, m.geom_pos[gid])], axis=1)
        quat = np.concatenate([f.xquat[:, bodies], quat_mul(bq, m.geom_quat[gid])], axis=1)
        poses = rr.Transform3D.columns(  # entity after entity: (entities * n, ...)
            translation=pos.transpose(1, 0, 2).reshape(-1, 3),
            quaternion=wxyz_to_xyzw(quat.transpose(1, 0, 2).reshape(-1, 4)),
        )
        return split_columns(paths, poses, n)

    def _pma_columns(self, pressure_bar: np.ndarray, n: int) -> list[EntityColumn]:
        """Colour columns of the PMAs from their pressures [bar] (n, 4), one ``columns`` call per
        archetype."""
        by_type: dict[type, list[_Geom]] = {}
        for geom in self.geoms:
            if geom.pma_joint is not None:
                by_type.setdefault(geom.archetype, []).append(geom)
        out = []
        for archetype, geoms in by_type.items():
            rgba = pressure_colors(pressure_bar[:, [g.pma_joint for g in geoms]].T.reshape(-1))
            columns = archetype.columns(**{_color_field(archetype): rgba})
            out += split_columns([g.path for g in geoms], columns, n)
        return out

    def _cable_chunks(self, t: np.ndarray, f: _Frames) -> Iterator[list[Chunk]]:
        """The cables' line strips in equal blocks of about CABLE_ROWS_PER_CHUNK frames (all
        cables of a block in one conversion)."""
        if not self.cables:
            return
        strips = _cable_strips(self.model, f, [tid for tid, _, _ in self.cables])
        blocks = max(1, round(t.size / CABLE_ROWS_PER_CHUNK))
        edges = np.linspace(0, t.size, blocks + 1).round().astype(int)
        for k0, k1 in zip(edges[:-1], edges[1:], strict=True):
            cols = [
                (path, STRIPS.descriptor, strip_rows(s[k0:k1]))
                for (_, path, _), s in zip(self.cables, strips, strict=True)
            ]
            yield make_chunks(cols, rr.TimeColumn(TIMELINE, duration=t[k0:k1]))


@dataclass
class _Frames:
    """Per-frame copies (n, ...) of the MjData fields the scene is drawn from."""

    FIELDS = (
        "xpos",
        "xquat",
        "geom_xpos",
        "geom_xmat",
        "wrap_xpos",
        "wrap_obj",
        "ten_wrapadr",
        "ten_wrapnum",
    )

    xpos: np.ndarray
    xquat: np.ndarray
    geom_xpos: np.ndarray
    geom_xmat: np.ndarray
    wrap_xpos: np.ndarray  # (n, nwrap, 6): two points per wrap object
    wrap_obj: np.ndarray  # (n, nwrap, 2)
    wrap_adr: np.ndarray  # ten_wrapadr (n, ntendon)
    wrap_num: np.ndarray  # ten_wrapnum (n, ntendon)


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is a run of consecutive integers (cheaper to assign)."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v`` (..., 3) by w-first unit quaternions ``q`` (..., 4), broadcast."""
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * np.cross(u, v)
    return v + w * t + np.cross(u, t)


def _arc_cylinder(p0, p1, p2, c, a):
    """Points (nf, ARC_POINTS, 3) from tangent point p1 to p2 around the axis (c, a) of a
    cylinder, turning the way the cable arrives from p0 (so arcs over 180 degrees are right)."""
    out = np.empty((len(c), ARC_POINTS, 3))
    _arc_cylinder_points(p1 if p0 is None else p0, p0 is not None, p1, p2, c, a, out)
    return out


@kernel
def _arc_cylinder_points(
    p0: np.ndarray,
    turned: bool,
    p1: np.ndarray,
    p2: np.ndarray,
    c: np.ndarray,
    a: np.ndarray,
    out: np.ndarray,
) -> None:
    """Fill ``out`` (nf, K, 3) with :func:`_arc_cylinder`'s points; ``turned``: use ``p0``.

    Compiled, in scalars: one pass over every frame's arc instead of some thirty NumPy passes.
    """
    two_pi = 2.0 * np.pi
    last = out.shape[1] - 1
    r1, r2, e1, e2 = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    for i in range(out.shape[0]):
        ax, ay, az = a[i, 0], a[i, 1], a[i, 2]
        h1 = h2 = 0.0
        for x in range(3):
            h1 += (p1[i, x] - c[i, x]) * a[i, x]
            h2 += (p2[i, x] - c[i, x]) * a[i, x]
        for x in range(3):
            r1[x] = p1[i, x] - c[i, x] - h1 * a[i, x]
            r2[x] = p2[i, x] - c[i, x] - h2 * a[i, x]
        big1 = np.sqrt(r1[0] ** 2 + r1[1] ** 2 + r1[2] ** 2)
        big2 = np.sqrt(r2[0] ** 2 + r2[1] ** 2 + r2[2] ** 2)
        for x in range(3):
            e1[x] = r1[x] / max(big1, 1e-12)
        e2[0] = ay * e1[2] - az * e1[1]
        e2[1] = az * e1[0] - ax * e1[2]
        e2[2] = ax * e1[1] - ay * e1[0]
        theta2 = np.arctan2(
            r2[0] * e2[0] + r2[1] * e2[1] + r2[2] * e2[2],
            r2[0] * e1[0] + r2[1] * e1[1] + r2[2] * e1[2],
        )
        turn = 0.0
        if turned:
            for x in range(3):
                turn += (p1[i, x] - p0[i, x]) * e2[x]
        if turn > 0:
            delta = np.mod(theta2, two_pi)
        elif turn < 0:
            delta = -np.mod(-theta2, two_pi)
        else:
            delta = theta2
        for k in range(last + 1):
            u = k / last
            th = delta * u
            rad = big1 + (big2 - big1) * u
            h = h1 + (h2 - h1) * u
            cos, sin = np.cos(th), np.sin(th)
            for x in range(3):
                out[i, k, x] = c[i, x] + h * a[i, x] + rad * (cos * e1[x] + sin * e2[x])


def _arc_sphere(p1, p2, c):
    """Great-circle points (nf, ARC_POINTS, 3) from p1 to p2 on a sphere centred at c."""
    v1, v2 = p1 - c, p2 - c
    n1 = np.linalg.norm(v1, axis=1)
    n2 = np.linalg.norm(v2, axis=1)
    d1, d2 = v1 / n1[:, None], v2 / n2[:, None]
    omega = np.arccos(np.clip(np.einsum("ij,ij->i", d1, d2), -1.0, 1.0))
    u = np.linspace(0.0, 1.0, ARC_POINTS)[None, :]
    s = np.sin(omega)[:, None]
    small = s < 1e-9
    w1 = np.where(small, 1.0 - u, np.sin((1.0 - u) * omega[:, None]) / np.where(small, 1.0, s))
    w2 = np.where(small, u, np.sin(u * omega[:, None]) / np.where(small, 1.0, s))
    rad = n1[:, None] + (n2 - n1)[:, None] * u
    dirs = w1[..., None] * d1[:, None] + w2[..., None] * d2[:, None]
    dirs /= np.linalg.norm(dirs, axis=2, keepdims=True)
    return c[:, None] + rad[..., None] * dirs


def _cable_strips(m: mujoco.MjModel, f: _Frames, tendons: Sequence[int]) -> list[np.ndarray]:
    """Each tendon's cable over all frames of ``f`` as strips (n, per_row, K, 3) [m].

    The rows (tendon, frame) are grouped by the structure of the tendon path (sites, pulleys and
    the types of the geoms it wraps, so usually one or two groups for all cables: wrapped and
    not) and each group is built vectorised over all its rows. A tendon's strips are padded to a
    common length by repeating their last point (zero-length segments draw nothing), and to a
    common count per frame by repeating the last branch (a pulley divides the path into
    branches).
    """
    n, count = f.xpos.shape[0], len(tendons)
    frame = np.tile(np.arange(n), count)  # rows tendon-major: row = tendon index * n + frame
    adr = f.wrap_adr[:, tendons].T.reshape(-1)
    num = f.wrap_num[:, tendons].T.reshape(-1)
    cols = np.arange(int(num.max()))
    valid = cols[None, :] < num[:, None]
    idx = np.where(valid, adr[:, None] + cols[None, :], 0)
    obj = np.where(valid, f.wrap_obj.reshape(n, -1)[frame[:, None], idx], -3)
    pts = f.wrap_xpos.reshape(n, -1, 3)[frame[:, None], idx]
    # A wrapped geom gives two tangent points; by its type, rows with the same path structure
    # build together whichever geoms they wrap.
    kind = np.where(obj >= 0, -10 - m.geom_type[np.maximum(obj, 0)], obj)
    gpos, gaxis = f.geom_xpos, f.geom_xmat[:, :, [2, 5, 8]]
    groups = [
        (rows, _branches(kind[rows[0]], pts[rows], obj[rows], frame[rows], gpos, gaxis))
        for rows in _same_rows(kind)
    ]
    out = []
    for c in range(count):
        mine = [
            (rows[sel] - c * n, sel, br) for rows, br in groups if (sel := rows // n == c).any()
        ]
        per_row = max(len(br) for _, _, br in mine)
        length = max(b.shape[1] for _, _, br in mine for b in br)
        strips = np.empty((n, per_row, length, 3))
        for frames, sel, branches in mine:
            for r in range(per_row):
                b = branches[min(r, len(branches) - 1)][sel]
                strips[frames, r, : b.shape[1]] = b
                strips[frames, r, b.shape[1] :] = b[:, -1:]
        out.append(strips)
    return out


def _same_rows(kind: np.ndarray) -> list[np.ndarray]:
    """Indices of the rows of each distinct row of ``kind``, found from runs of equal rows (cheap
    when consecutive rows repeat, as frames do)."""
    starts = np.flatnonzero(np.r_[True, np.any(kind[1:] != kind[:-1], axis=1)])
    ends = np.r_[starts[1:], len(kind)]
    runs: dict[bytes, list[np.ndarray]] = {}
    for s, e in zip(starts, ends, strict=True):
        runs.setdefault(kind[s].tobytes(), []).append(np.arange(s, e))
    return [np.concatenate(r) for r in runs.values()]


def _branches(
    kind: np.ndarray,
    P: np.ndarray,
    obj: np.ndarray,
    frame: np.ndarray,
    gpos: np.ndarray,
    gaxis: np.ndarray,
) -> list[np.ndarray]:
    """The branches (rows, K, 3) [m] of rows sharing the path structure ``kind`` (W,): their wrap
    points ``P`` (rows, W, 3) [m], objects ``obj`` (rows, W) and frames (rows,); every frame's
    geom centres [m] and z axes ``gpos``, ``gaxis`` (n, ngeom, 3)."""
    branches, current = [], []
    count = int(np.count_nonzero(kind != -3))
    i = 0
    while i < count:
        k = int(kind[i])
        if k == -2:  # pulley: ends a branch
            if current:
                branches.append(np.concatenate(current, axis=1))
            current = []
            i += 1
            continue
        if k <= -10:  # the two tangent points on a wrapped geom
            g = obj[:, i]
            c, a = gpos[frame, g], gaxis[frame, g]
            if -10 - k == _G.mjGEOM_CYLINDER:
                p0 = P[:, i - 1] if i > 0 and kind[i - 1] != -2 else None
                current.append(_arc_cylinder(p0, P[:, i], P[:, i + 1], c, a))
            else:
                current.append(_arc_sphere(P[:, i], P[:, i + 1], c))
            i += 2
            continue
        current.append(P[:, i : i + 1])
        i += 1
    if current:
        branches.append(np.concatenate(current, axis=1))
    return branches
