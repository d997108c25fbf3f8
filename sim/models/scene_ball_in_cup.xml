<!--
  Ball-in-a-cup (thesis 4.5.1, 5.5.5, 6.2.4): the LWR 4+ (lwr4plus.xml) holds
  a cup (tool_cup.xml, attached at the flange by sim/tasks/scene.py in place
  of the planing tool); a ball hangs from the cup on a string.

  String: a limited spatial tendon from the cup's "string_anchor" to the
  ball's centre, range [0, L] (L = the task parameter, set by scene.py):
  slack while shorter than L, an inextensible limit constraint when taut
  (stiff solreflimit; tests/sim/test_skill_tasks.py checks that it never
  stretches more than 1 % and that it goes slack in flight).

  Ball (ESTIMATED, a light plastic toy ball): radius 20 mm, 5 g. Air drag
  through MuJoCo's fluid model: option density / viscosity (air: 1.2
  kg/m^3, 1.8e-5 Pa s; the environments 1-5 change the density) and the
  ellipsoid model on the ball geom (fluidshape="ellipsoid", default
  coefficients).

  Frame: base frame, z up. The swing happens in the base y-z plane (A1 = 90 deg).
-->
<mujoco model="lwr4plus_ball_in_cup">
  <include file="lwr4plus.xml"/>
  <!-- Semi-implicit Euler: implicitfast would also differentiate the fluid forces every
       step (half the cost of a rollout); the position law's damping is stable explicit at
       1 ms (kv dt / M_ii <= 0.2 on every joint). -->
  <option density="1.2" viscosity="1.8e-5" integrator="Euler" jacobian="auto"/>

  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <worldbody>
    <light name="top" pos="0 0.5 2.0" dir="0 0 -1"/>
    <body name="ball" pos="0 0.55 0.2">
      <freejoint name="ball"/>
      <geom name="ball" type="sphere" size="0.02" mass="0.005" contype="8" conaffinity="4"
            condim="3" friction="0.6 0.005 0.0001" fluidshape="ellipsoid" rgba="0.95 0.85 0.2 1"/>
      <site name="ball_centre" size="0.003"/>
    </body>
  </worldbody>

  <tendon>
    <spatial name="string" limited="true" range="0 0.37" width="0.001"
             solreflimit="0.002 1" solimplimit="0.99 0.999 0.001" rgba="0.9 0.9 0.9 1">
      <site site="tool/string_anchor"/>
      <site site="ball_centre"/>
    </spatial>
  </tendon>

  <sensor>
    <framepos name="ball_pos" objtype="site" objname="ball_centre"/>
    <framelinvel name="ball_vel" objtype="site" objname="ball_centre"/>
    <framepos name="rim_pos" objtype="site" objname="tool/rim"/>
    <framezaxis name="rim_axis" objtype="site" objname="tool/rim"/>
    <tendonpos name="string_length" tendon="string"/>
  </sensor>
</mujoco>
