<!--
  Planing scene: the LWR 4+ with the plane tool (lwr4plus.xml), a table
  whose top is the robot's base plane (z = 0) and a board on it.
  Board: 0.58 m x 0.26 m x 0.03 m (board A of the thesis' Table 3.1 is
  58 x 26 cm), long side along the base y axis, centred 0.55 m in front of
  the robot, so every point of it is reached with the elbow bent
  (wrist-to-shoulder distance <= 0.63 m of the 0.79 m reach).
  Steel sole on dry wood: friction 0.3 (HARDWARE.md section 3 gives 0.1-0.6),
  applied by sim/arm_physics.py (condim 1 here: MuJoCo gives the normal force).
-->
<mujoco model="lwr4plus_planing">
  <include file="lwr4plus.xml"/>

  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <worldbody>
    <light name="top" pos="0.5 0 2.0" dir="0 0 -1"/>
    <geom name="table" type="box" size="0.4 0.55 0.02" pos="0.55 0 -0.02"
          contype="0" conaffinity="3" rgba="0.5 0.5 0.5 1"/>
    <body name="board" pos="0.55 0 0.015">
      <geom name="board" type="box" size="0.13 0.29 0.015"
            contype="0" conaffinity="3" condim="1" friction="0.3 0.005 0.0001"
            rgba="0.82 0.66 0.45 1"/>
      <site name="board_top" pos="0 0 0.015" size="0.005"/>
    </body>
  </worldbody>
</mujoco>
