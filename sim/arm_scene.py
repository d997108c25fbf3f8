"""The MJCF scenes of the emulated LWR 4+ and the checks ArmPhysics needs them to pass."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from sim.kinematics import JOINT_COUNT

MODELS_DIR = Path(__file__).resolve().parent / "models"
# The skill tasks' scenes are the bare arm's: their balls are sim/task_emulation.py's, beside it.
SCENES = {"planing": "scene_planing.xml", "bare": "scene_bare.xml", "ball-in-a-cup": "scene_bare.xml",
          "basketball": "scene_bare.xml"}


class ArmPhysicsError(ValueError):
    """A bad scene, command, site or joint configuration for ArmPhysics."""


def scene_path(scene: str) -> Path:
    if scene in SCENES:
        return MODELS_DIR / SCENES[scene]
    path = Path(scene)
    if path.suffix == ".xml" and path.is_file():
        return path
    raise ArmPhysicsError(
        f"unknown scene {scene!r}: use one of {sorted(SCENES)} or the path of an MJCF file"
    )


REQUIRED_NAMES = {
    mujoco.mjtObj.mjOBJ_SITE: ("tcp", "flange", "ft_site", "knob", "handle"),
    mujoco.mjtObj.mjOBJ_BODY: ("ft_sensor", "hand_plane"),
    mujoco.mjtObj.mjOBJ_SENSOR: ("ft_force", "ft_torque"),
    mujoco.mjtObj.mjOBJ_KEY: ("home",),
}


def inertia_diagonal_addresses(m: mujoco.MjModel) -> np.ndarray:
    """Indices of the joint-space inertia's diagonal in MjData.M (rows in compressed sparse form)."""
    addresses = np.empty(m.nv, dtype=np.intp)
    for i in range(m.nv):
        row = range(m.M_rowadr[i], m.M_rowadr[i] + m.M_rownnz[i])
        addresses[i] = next(k for k in row if m.M_colind[k] == i)
    return addresses


def check_scene(m: mujoco.MjModel, path: Path) -> None:
    if m.nv != JOINT_COUNT or m.nq != JOINT_COUNT:
        raise ArmPhysicsError(f"scene {path} must have exactly 7 hinge joints, has nq={m.nq}")
    if m.opt.cone != mujoco.mjtCone.mjCONE_ELLIPTIC:
        raise ArmPhysicsError(f"scene {path} must use elliptic friction cones (option cone='elliptic')")
    for kind, names in REQUIRED_NAMES.items():
        for name in names:
            if mujoco.mj_name2id(m, kind, name) < 0:
                raise ArmPhysicsError(f"scene {path} lacks the {kind.name[6:].lower()} {name!r}")
