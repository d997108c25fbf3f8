<!--
  Basketball tool: a ball holder (a shallow cup on a 70 cm stem, a throwing spoon)
  for the LWR 4+ flange.
  Written for this project (no meshes). sim/tasks/scene.py attaches body
  "holder" at the arm's "flange" site in place of the planing tool; the
  holder opens along flange +z.

  The stem is long so that the throw reaches the baskets within the LWR's axis
  speeds (A2 110 deg/s): the ball's speed at release is A2's and A5's rates
  times the lever. The 10 cm stem this holder had needed A2 at 178 deg/s for a
  180 cm basket; within 90 % of the axis speeds a 50 cm stem throws 2.2 m, this
  one 2.8 m, beyond the farthest basket (240 cm).
  ESTIMATED dimensions: aluminium stem 20 mm diameter, 700 mm long; cup
  inner radius 42 mm, inner depth 30 mm, 12 wall boxes. Site "seat": where
  the ball's centre rests (on the cup bottom).
  Collision: holder geoms contype 4 / conaffinity 8 meet only the ball.
-->
<mujoco model="tool_ball_holder">
  <compiler angle="degree"/>
  <default>
    <default class="holder">
      <geom contype="4" conaffinity="8" condim="3" friction="0.5 0.005 0.0001"
            density="1050" rgba="0.2 0.35 0.8 1"/>
    </default>
  </default>
  <worldbody>
    <body name="holder" childclass="holder">
      <geom name="stem" type="cylinder" size="0.01 0.3500" pos="0 0 0.3500" density="2700" rgba="0.6 0.6 0.65 1"/>
      <geom name="holder_bottom" type="cylinder" size="0.047 0.0025" pos="0 0 0.7025"/>
      <site name="seat" pos="0 0 0.7400" size="0.004"/>
      <geom name="wall00" type="box" size="0.0025 0.0115 0.015" pos="0.0445 0.0000 0.7200" euler="0 0 0"/>
      <geom name="wall01" type="box" size="0.0025 0.0115 0.015" pos="0.0385 0.0223 0.7200" euler="0 0 30"/>
      <geom name="wall02" type="box" size="0.0025 0.0115 0.015" pos="0.0223 0.0385 0.7200" euler="0 0 60"/>
      <geom name="wall03" type="box" size="0.0025 0.0115 0.015" pos="0.0000 0.0445 0.7200" euler="0 0 90"/>
      <geom name="wall04" type="box" size="0.0025 0.0115 0.015" pos="-0.0223 0.0385 0.7200" euler="0 0 120"/>
      <geom name="wall05" type="box" size="0.0025 0.0115 0.015" pos="-0.0385 0.0223 0.7200" euler="0 0 150"/>
      <geom name="wall06" type="box" size="0.0025 0.0115 0.015" pos="-0.0445 0.0000 0.7200" euler="0 0 180"/>
      <geom name="wall07" type="box" size="0.0025 0.0115 0.015" pos="-0.0385 -0.0223 0.7200" euler="0 0 210"/>
      <geom name="wall08" type="box" size="0.0025 0.0115 0.015" pos="-0.0223 -0.0385 0.7200" euler="0 0 240"/>
      <geom name="wall09" type="box" size="0.0025 0.0115 0.015" pos="0.0000 -0.0445 0.7200" euler="0 0 270"/>
      <geom name="wall10" type="box" size="0.0025 0.0115 0.015" pos="0.0223 -0.0385 0.7200" euler="0 0 300"/>
      <geom name="wall11" type="box" size="0.0025 0.0115 0.015" pos="0.0385 -0.0223 0.7200" euler="0 0 330"/>
    </body>
  </worldbody>
</mujoco>
