"""MuJoCo's force/torque sensor as an independent oracle for the static model.

MuJoCo reports the wrench the parent exerts on the child subtree (it holds
the tool up), the opposite sign of this package's convention (the load the
tool exerts on the sensor, f = m g_s for a hanging mass): the emulator has
to negate it. This pins that fact and checks the fit against it.
"""

import mujoco
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from calibration.poses import suggested_orientations
from calibration.tool_load import check_known_mass, fit_tool_load

MASS_KG = 1.5
COM_SENSOR_M = np.array([0.01, -0.02, 0.08])
SITE_QUAT = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_quat(scalar_first=True)

WRIST_XML = f"""
<mujoco>
  <option gravity="0 0 -9.80665"/>
  <worldbody>
    <body name="flange" mocap="true" pos="0 0 1">
      <body name="sensor" quat="{' '.join(map(str, SITE_QUAT))}">
        <site name="sensing_origin"/>
        <body name="tool">
          <geom type="sphere" size="0.01" mass="{MASS_KG}" pos="{' '.join(map(str, COM_SENSOR_M))}"/>
        </body>
      </body>
    </body>
  </worldbody>
  <sensor><force site="sensing_origin"/><torque site="sensing_origin"/></sensor>
</mujoco>
"""


def _reading(model, data, R_base_flange):
    data.mocap_quat[0] = Rotation.from_matrix(R_base_flange).as_quat(scalar_first=True)
    mujoco.mj_forward(model, data)
    return -data.sensordata.copy()  # reaction -> load on the sensor


def test_fit_recovers_the_mujoco_tool():
    model = mujoco.MjModel.from_xml_string(WRIST_XML)
    data = mujoco.MjData(model)
    R_flange_sensor = Rotation.from_quat(SITE_QUAT, scalar_first=True).as_matrix()
    start = Rotation.from_euler("xy", [15, -25], degrees=True).as_matrix() @ R_flange_sensor
    poses = [o.rotation_base_sensor for o in suggested_orientations(start)]
    readings = [_reading(model, data, R_bs @ R_flange_sensor.T) for R_bs in poses]
    load = fit_tool_load(np.array(poses), np.array(readings))
    check_known_mass(load, MASS_KG, relative_tolerance=1e-6)
    np.testing.assert_allclose(load.com_sensor_m, COM_SENSOR_M, atol=1e-9)
    np.testing.assert_allclose(load.force_bias_n, 0.0, atol=1e-9)
    assert load.force_residual_rms_n < 1e-9


def test_mujoco_reports_the_reaction_sign():
    model = mujoco.MjModel.from_xml_string(WRIST_XML)
    data = mujoco.MjData(model)
    data.mocap_quat[0] = Rotation.from_quat(SITE_QUAT, scalar_first=True).inv().as_quat(scalar_first=True)
    mujoco.mj_forward(model, data)  # sensor axes now aligned with the base: gravity along -z
    assert data.sensordata[2] == pytest.approx(+MASS_KG * 9.80665)
