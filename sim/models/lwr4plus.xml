<!--
  KUKA LWR 4+ with the planing tool, written for this project (no meshes).

  Sources:
  - Kinematics: standard Denavit-Hartenberg parameters, every a = 0,
    d = [0.3105, 0, 0.400, 0, 0.390, 0, 0.078] m,
    alpha = [pi/2, -pi/2, -pi/2, pi/2, pi/2, -pi/2, 0]
    (as used by the DQ Robotics and P. Corke's Robotics Toolbox LWR models;
    project notes: shared/HARDWARE.md section 3). Body i is DH frame i-1
    rotated by joint i about its z axis; the child body of link i sits at
    Tz(d_i) Rx(alpha_i). sim/kinematics.py holds the same table and the
    tests compare both.
  - Joint ranges A1, A2, E1, A3, A4, A5, A6: +-170, +-120, +-170, +-120,
    +-170, +-120, +-170 deg (open LWR description, HARDWARE.md section 3).
  - Link masses: C. Gaz, F. Flacco, A. De Luca, "Extracting feasible robot
    parameters from dynamic coefficients using nonlinear optimization
    methods", ICRA 2016: 4.19, 4.30, 3.66, 2.38, 1.70, 0.40, 0.65 kg.
  - ESTIMATED (not from the paper): centres of mass (placed on each link's
    axis, roughly mid-link) and inertias (solid cylinders / a sphere of the
    link's visible size at the stated mass; positive definite by
    construction, triangle inequality holds).
  - Joint armature 0.05 kg m^2 (reflected rotor inertia, ESTIMATED; it also
    keeps a J^T impedance law at 1 kHz from chattering on the light wrist),
    viscous damping (0.2 Nm s/rad) and Coulomb friction (frictionloss
    0.05 Nm) are parameters: no identified LWR joint friction is public.
  - Tool (ESTIMATED dimensions): aluminium plate on the flange carrying the
    knob and the handle a person pushes; ATI Mini45 (diameter 45 mm, height
    15.7 mm, sensing origin 6.9 mm above the tool-side face; ATI data
    sheet); a tool adapter; a No. 4 sized hand plane (1.2-2.0 kg class),
    here 1.40 kg of sole, casting, frog, iron and mounting column.

  Frames: the tool frame (body tool_plate) is the flange frame rotated
  180 deg about y, so at the home pose it is aligned with the base frame
  (z up, away from the board). The "tcp" site (sole bottom, under the iron)
  has the tool frame's orientation: +z of the task frame points from the
  board into the plane. "ft_site" has the flange's orientation (z from the
  robot toward the plane).

  Collision: arm and tool geoms never collide with each other (contype 2 /
  conaffinity 0 on the robot); the plane's sole has contype 1; scene geoms
  use contype 0 / conaffinity 3 so they touch both. The sole (and the board)
  have condim 1: MuJoCo computes only their normal force, and
  sim/arm_physics.py adds Coulomb friction with the coefficient stated here,
  because MuJoCo's soft sliding friction makes a sliding sole hop.
-->
<mujoco model="lwr4plus">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.001" integrator="implicitfast" cone="elliptic" jacobian="dense"/>

  <default>
    <default class="lwr">
      <joint type="hinge" axis="0 0 1" armature="0.05" damping="0.2" frictionloss="0.05"/>
      <geom contype="2" conaffinity="0" group="1" rgba="0.95 0.55 0.1 1"/>
      <default class="tool">
        <geom rgba="0.75 0.77 0.8 1"/>
      </default>
      <default class="sole">
        <geom contype="1" conaffinity="0" condim="1" friction="0.3 0.005 0.0001" rgba="0.3 0.3 0.33 1"/>
      </default>
      <default class="visual_only">
        <geom contype="0" conaffinity="0" rgba="0.55 0.55 0.6 1"/>
      </default>
    </default>
  </default>

  <worldbody>
    <body name="base" childclass="lwr">
      <geom name="base_geom" type="cylinder" size="0.07 0.055" pos="0 0 0.055" rgba="0.3 0.3 0.3 1"/>
      <site name="base_site" pos="0 0 0" size="0.01"/>

      <body name="link1">
        <joint name="A1" range="-170 170"/>
        <inertial pos="0 0 0.21" mass="4.19" diaginertia="0.017738 0.017738 0.007542"/>
        <geom type="capsule" fromto="0 0 0.12 0 0 0.30" size="0.06"/>

        <body name="link2" pos="0 0 0.3105" axisangle="1 0 0 90">
          <joint name="A2" range="-120 120"/>
          <inertial pos="0 0.1 0" mass="4.30" diaginertia="0.018207 0.00774 0.018207"/>
          <geom type="capsule" fromto="0 0 0 0 0.2 0" size="0.06"/>

          <body name="link3" axisangle="1 0 0 -90">
            <joint name="E1" range="-170 170"/>
            <inertial pos="0 0 0.30" mass="3.66" diaginertia="0.015494 0.015494 0.006588"/>
            <geom type="capsule" fromto="0 0 0.2 0 0 0.4" size="0.06"/>

            <body name="link4" pos="0 0 0.400" axisangle="1 0 0 -90">
              <joint name="A3" range="-120 120"/>
              <inertial pos="0 -0.09 0" mass="2.38" diaginertia="0.00896 0.0036 0.00896"/>
              <geom type="capsule" fromto="0 0 0 0 -0.19 0" size="0.055"/>

              <body name="link5" axisangle="1 0 0 90">
                <joint name="A4" range="-170 170"/>
                <inertial pos="0 0 0.27" mass="1.70" diaginertia="0.006729 0.006729 0.002125"/>
                <geom type="capsule" fromto="0 0 0.19 0 0 0.36" size="0.05"/>

                <body name="link6" pos="0 0 0.390" axisangle="1 0 0 90">
                  <joint name="A5" range="-120 120"/>
                  <inertial pos="0 0.005 0" mass="0.40" diaginertia="0.0004 0.0004 0.0004"/>
                  <geom type="sphere" size="0.05"/>

                  <body name="link7" axisangle="1 0 0 -90">
                    <joint name="A6" range="-170 170"/>
                    <inertial pos="0 0 0.055" mass="0.65" diaginertia="0.000385 0.000385 0.00052"/>
                    <geom type="cylinder" fromto="0 0 0.03 0 0 0.078" size="0.04" rgba="0.3 0.3 0.3 1"/>
                    <site name="flange" pos="0 0 0.078" size="0.01"/>

                    <!-- Tool frame = flange rotated 180 deg about y. -->
                    <body name="tool_plate" childclass="tool" pos="0 0 0.078" axisangle="0 1 0 180">
                      <geom name="plate" type="box" size="0.05 0.11 0.006" pos="0 0 -0.006" density="2700"/>
                      <geom name="knob_stem" type="cylinder" fromto="0 0.085 0 0 0.085 0.03" size="0.01" density="2700"/>
                      <geom name="knob" type="sphere" size="0.022" pos="0 0.085 0.045" density="700" rgba="0.45 0.25 0.1 1"/>
                      <site name="knob" pos="0 0.085 0.045" size="0.01"/>
                      <geom name="handle" type="capsule" fromto="0 -0.08 0.0 0 -0.10 0.06" size="0.014" density="700" rgba="0.45 0.25 0.1 1"/>
                      <site name="handle" pos="0 -0.095 0.045" size="0.01"/>
                      <!-- ATI Mini45, robot-side half. -->
                      <geom name="ft_robot_side" type="cylinder" size="0.0225 0.004" pos="0 0 -0.016" mass="0.045" rgba="0.6 0.6 0.65 1"/>

                      <!-- Everything from here down is what the sensor measures. -->
                      <body name="ft_sensor" pos="0 0 -0.0208">
                        <site name="ft_site" axisangle="0 1 0 180" size="0.008"/>
                        <geom name="ft_tool_side" type="cylinder" size="0.0225 0.00385" pos="0 0 -0.00305" mass="0.045" rgba="0.6 0.6 0.65 1"/>
                        <geom name="tool_adapter" type="cylinder" size="0.03 0.003" pos="0 0 -0.0099" density="2700"/>

                        <!-- Hand plane; body origin = sole bottom under the iron. -->
                        <body name="hand_plane" pos="0 0 -0.0829">
                          <geom name="sole" class="sole" type="box" size="0.03 0.12 0.006" pos="0 0.015 0.006" mass="0.75"/>
                          <geom name="cheek_left" class="visual_only" type="box" size="0.003 0.1 0.018" pos="0.027 0.015 0.03" mass="0.1"/>
                          <geom name="cheek_right" class="visual_only" type="box" size="0.003 0.1 0.018" pos="-0.027 0.015 0.03" mass="0.1"/>
                          <geom name="frog" class="visual_only" type="box" size="0.02 0.02 0.015" pos="0 -0.035 0.03" mass="0.15"/>
                          <geom name="blade" class="visual_only" type="box" size="0.025 0.0015 0.055" pos="0 -0.0389 0.0394" axisangle="1 0 0 45" mass="0.2" rgba="0.8 0.8 0.85 1"/>
                          <geom name="mount_column" class="visual_only" type="box" size="0.012 0.012 0.02" pos="0 0.02 0.05" mass="0.1"/>
                          <site name="tcp" pos="0 0 0" size="0.006"/>
                        </body>
                      </body>
                    </body>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <sensor>
    <force name="ft_force" site="ft_site"/>
    <torque name="ft_torque" site="ft_site"/>
  </sensor>

  <!-- home: A1 = E1 = A4 = A6 = 0, A2 = -50.15, A3 = 91.33, A5 = -38.52 deg
       (planar IK, elbow up): tcp at (0.55, 0, 0.08) m in the base frame with the
       tool frame aligned to the base frame, i.e. in scene_planing.xml the sole is
       5 cm above the board's top face (z = 0.03 m), parallel to it, over its centre,
       and the plane points along the board (+y). -->
  <keyframe>
    <key name="home" qpos="0 -0.875278 0 1.593935 0 -0.67238 0"/>
  </keyframe>
</mujoco>
