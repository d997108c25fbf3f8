"""Where the planing scene's bench board lies in the world frame (the MuJoCo geom "board")."""
from __future__ import annotations

import dataclasses

from sim.planing_errors import PlaningEmulationError


@dataclasses.dataclass(frozen=True)
class BoardPlacement:
    """Where the bench board lies in the world (base) frame: metres, unit vectors."""

    centre_m: tuple[float, float, float]  # centre of the top face
    along_axis: tuple[float, float, float]  # the grain, forward
    across_axis: tuple[float, float, float]
    up_axis: tuple[float, float, float]  # out of the top face
    length_m: float
    width_m: float

    @classmethod
    def from_physics(cls, physics) -> "BoardPlacement":
        """The placement of the geom "board" of an ArmPhysics scene; PlaningEmulationError without one."""
        import mujoco

        model, data = physics.model, physics.data
        geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "board")
        if geom < 0:
            raise PlaningEmulationError("this scene has no board (geom 'board'): use the planing scene")
        size = model.geom_size[geom]
        axes = data.geom_xmat[geom].reshape(3, 3)
        long_ix = 0 if size[0] >= size[1] else 1
        along, across, up = axes[:, long_ix], axes[:, 1 - long_ix], axes[:, 2]
        if long_ix == 1:  # keep (along, across, up) right-handed
            across = -across
        centre = data.geom_xpos[geom] + size[2] * up
        return cls(tuple(map(float, centre)), tuple(map(float, along)), tuple(map(float, across)),
                   tuple(map(float, up)), float(2 * size[long_ix]), float(2 * size[1 - long_ix]))
