<!--
  Ball-in-a-cup tool: a plastic cup on a short adapter, for the LWR 4+ flange.
  Written for this project (no meshes). sim/tasks/scene.py attaches body
  "cup" at the arm's "flange" site in place of the planing tool; its z axis
  is the flange's (out of the flange), so the cup opens along flange +z.

  ESTIMATED dimensions (a children's ball-in-a-cup toy, scaled to the
  thesis' 29-43 cm strings): inner radius 45 mm, inner depth 90 mm, wall and
  bottom 5 mm; the wall is 20 boxes on a circle (MuJoCo has no hollow
  cylinder). Mass ~0.15 kg with the adapter (ABS, 1050 kg/m^3).

  Sites: "string_anchor" (inside, on the bottom: where the string is tied),
  "rim" (centre of the rim plane; its z axis is the cup's axis).
  Collision: cup geoms contype 4 / conaffinity 8 meet only the ball
  (contype 8 / conaffinity 4), never the arm (contype 2 / conaffinity 0).
-->
<mujoco model="tool_cup">
  <compiler angle="degree"/>
  <default>
    <default class="cup">
      <geom contype="4" conaffinity="8" condim="3" friction="0.6 0.005 0.0001"
            density="1050" rgba="0.85 0.15 0.15 1"/>
    </default>
  </default>
  <worldbody>
    <body name="cup" childclass="cup">
      <geom name="adapter" type="cylinder" size="0.03 0.01" pos="0 0 0.01" density="2700" rgba="0.6 0.6 0.65 1"/>
      <geom name="cup_bottom" type="cylinder" size="0.05 0.0025" pos="0 0 0.0225"/>
      <site name="string_anchor" pos="0 0 0.025" size="0.004"/>
      <site name="rim" pos="0 0 0.115" size="0.004" rgba="1 1 1 0.3"/>
      <geom name="wall00" type="box" size="0.0025 0.0083 0.045" pos="0.0475 0.0000 0.07" euler="0 0 0"/>
      <geom name="wall01" type="box" size="0.0025 0.0083 0.045" pos="0.0452 0.0147 0.07" euler="0 0 18"/>
      <geom name="wall02" type="box" size="0.0025 0.0083 0.045" pos="0.0384 0.0279 0.07" euler="0 0 36"/>
      <geom name="wall03" type="box" size="0.0025 0.0083 0.045" pos="0.0279 0.0384 0.07" euler="0 0 54"/>
      <geom name="wall04" type="box" size="0.0025 0.0083 0.045" pos="0.0147 0.0452 0.07" euler="0 0 72"/>
      <geom name="wall05" type="box" size="0.0025 0.0083 0.045" pos="0.0000 0.0475 0.07" euler="0 0 90"/>
      <geom name="wall06" type="box" size="0.0025 0.0083 0.045" pos="-0.0147 0.0452 0.07" euler="0 0 108"/>
      <geom name="wall07" type="box" size="0.0025 0.0083 0.045" pos="-0.0279 0.0384 0.07" euler="0 0 126"/>
      <geom name="wall08" type="box" size="0.0025 0.0083 0.045" pos="-0.0384 0.0279 0.07" euler="0 0 144"/>
      <geom name="wall09" type="box" size="0.0025 0.0083 0.045" pos="-0.0452 0.0147 0.07" euler="0 0 162"/>
      <geom name="wall10" type="box" size="0.0025 0.0083 0.045" pos="-0.0475 0.0000 0.07" euler="0 0 180"/>
      <geom name="wall11" type="box" size="0.0025 0.0083 0.045" pos="-0.0452 -0.0147 0.07" euler="0 0 198"/>
      <geom name="wall12" type="box" size="0.0025 0.0083 0.045" pos="-0.0384 -0.0279 0.07" euler="0 0 216"/>
      <geom name="wall13" type="box" size="0.0025 0.0083 0.045" pos="-0.0279 -0.0384 0.07" euler="0 0 234"/>
      <geom name="wall14" type="box" size="0.0025 0.0083 0.045" pos="-0.0147 -0.0452 0.07" euler="0 0 252"/>
      <geom name="wall15" type="box" size="0.0025 0.0083 0.045" pos="0.0000 -0.0475 0.07" euler="0 0 270"/>
      <geom name="wall16" type="box" size="0.0025 0.0083 0.045" pos="0.0147 -0.0452 0.07" euler="0 0 288"/>
      <geom name="wall17" type="box" size="0.0025 0.0083 0.045" pos="0.0279 -0.0384 0.07" euler="0 0 306"/>
      <geom name="wall18" type="box" size="0.0025 0.0083 0.045" pos="0.0384 -0.0279 0.07" euler="0 0 324"/>
      <geom name="wall19" type="box" size="0.0025 0.0083 0.045" pos="0.0452 -0.0147 0.07" euler="0 0 342"/>
    </body>
  </worldbody>
</mujoco>
