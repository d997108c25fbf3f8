"""The emulator's MJCF drawn as Viser primitives: every drawable geom, in place."""
import mujoco
import numpy as np
import viser

from ui.model_scene import ModelScene

HOME = [0, -0.875278, 0, 1.593935, 0, -0.67238, 0]


def test_every_geom_of_the_planing_scene_is_drawn_where_mujoco_puts_it():
    model = mujoco.MjModel.from_xml_path("sim/models/scene_planing.xml")
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        drawing = ModelScene(server.scene, model)
        kinds = [int(k) for k in model.geom_type]
        assert len(drawing._frames) == model.ngeom  # boxes, spheres, capsules, cylinders: none skipped
        drawing.update(HOME)
        data = mujoco.MjData(model)
        data.qpos[:7] = HOME
        mujoco.mj_kinematics(model, data)
        for g, frame in drawing._frames:
            np.testing.assert_allclose(frame.position, data.geom_xpos[g], atol=1e-9)
        capsule = kinds.index(int(mujoco.mjtGeom.mjGEOM_CAPSULE))
        assert f"/robot/geom{capsule}/body" in server.scene._handle_from_node_name
        pos, wxyz = drawing.site_pose("tcp")
        np.testing.assert_allclose(pos, [0.55, 0.0, 0.08], atol=1e-3)
    finally:
        server.stop()
