"""The emulator's own MuJoCo model, drawn in a Viser scene.

Each visible geom (box, capsule, cylinder, sphere, plane) becomes a Viser
primitive under a frame per geom; ``update(q_rad)`` runs MuJoCo's forward
kinematics on a private MjData and moves those frames. A capsule is drawn as
a cylinder with two end spheres. Meshes, height fields and SDFs are not used by
the project's models and are skipped.
"""
from __future__ import annotations

import mujoco
import numpy as np
import viser

# Plain ints: numpy's int32 geom types do not compare equal to pybind enums inside `in`.
_BOX, _SPHERE, _CAPSULE, _CYLINDER, _ELLIPSOID, _PLANE = (
    int(g) for g in (
        mujoco.mjtGeom.mjGEOM_BOX, mujoco.mjtGeom.mjGEOM_SPHERE, mujoco.mjtGeom.mjGEOM_CAPSULE,
        mujoco.mjtGeom.mjGEOM_CYLINDER, mujoco.mjtGeom.mjGEOM_ELLIPSOID, mujoco.mjtGeom.mjGEOM_PLANE,
    )
)
_DRAWN = {_BOX, _SPHERE, _CAPSULE, _CYLINDER, _ELLIPSOID, _PLANE}


def _rgb(rgba) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in rgba[:3])


def _wxyz(xmat: np.ndarray) -> np.ndarray:
    quat = np.empty(4)
    mujoco.mju_mat2Quat(quat, xmat)
    return quat


class ModelScene:
    """A live drawing of a MuJoCo model's geoms under ``root`` in ``scene``."""

    def __init__(self, scene: viser.SceneApi, model: mujoco.MjModel, root: str = "/robot"):
        self._model = model
        self._data = mujoco.MjData(model)
        self._joint_qpos = [
            int(model.jnt_qposadr[j]) for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE
        ][:7]
        self._frames: list[tuple[int, viser.FrameHandle]] = []
        mujoco.mj_forward(model, self._data)
        for g in range(model.ngeom):
            if int(model.geom_type[g]) not in _DRAWN or model.geom_rgba[g][3] == 0:
                continue
            name = f"{root}/geom{g}"
            frame = scene.add_frame(name, show_axes=False)
            self._add_primitive(scene, name, g)
            self._frames.append((g, frame))
        self._place()

    def _add_primitive(self, scene: viser.SceneApi, name: str, g: int) -> None:
        m = self._model
        kind = int(m.geom_type[g])
        size = m.geom_size[g]
        color = _rgb(m.geom_rgba[g])
        opacity = float(m.geom_rgba[g][3]) if m.geom_rgba[g][3] < 1 else None
        if kind == _BOX:
            scene.add_box(f"{name}/box", color=color, dimensions=tuple(2 * size), opacity=opacity)
        elif kind == _SPHERE:
            scene.add_icosphere(f"{name}/sphere", radius=float(size[0]), color=color, opacity=opacity)
        elif kind in (_CYLINDER, _CAPSULE):
            radius, half = float(size[0]), float(size[1])
            scene.add_cylinder(f"{name}/body", radius=radius, height=2 * half, color=color, opacity=opacity)
            if kind == _CAPSULE:
                for i, z in enumerate((-half, half)):
                    scene.add_icosphere(
                        f"{name}/cap{i}", radius=radius, color=color, position=(0.0, 0.0, z), opacity=opacity
                    )
        elif kind == _ELLIPSOID:
            scene.add_icosphere(f"{name}/ellipsoid", radius=1.0, scale=tuple(size), color=color, opacity=opacity)
        elif kind == _PLANE:
            extent = size[:2] if size[0] > 0 else (2.0, 2.0)
            scene.add_box(f"{name}/plane", color=color, dimensions=(2 * extent[0], 2 * extent[1], 0.002))

    def _place(self) -> None:
        d = self._data
        for g, frame in self._frames:
            frame.position = d.geom_xpos[g].copy()
            frame.wxyz = _wxyz(d.geom_xmat[g])

    def update(self, q_rad) -> None:
        """Move the drawing to joint angles ``q_rad`` (7 values, radians)."""
        for adr, q in zip(self._joint_qpos, q_rad):
            self._data.qpos[adr] = q
        mujoco.mj_kinematics(self._model, self._data)
        self._place()

    def site_pose(self, site: str) -> tuple[np.ndarray, np.ndarray]:
        """Position (m) and wxyz orientation of a named site at the last update."""
        sid = mujoco.mj_name2id(self._model, mujoco.mjtObj.mjOBJ_SITE, site)
        if sid < 0:
            raise KeyError(f"model has no site {site!r}")
        return self._data.site_xpos[sid].copy(), _wxyz(self._data.site_xmat[sid])
