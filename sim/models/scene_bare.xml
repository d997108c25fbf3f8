<!-- The LWR 4+ with the plane tool (lwr4plus.xml) in free space: no table, no board. -->
<mujoco model="lwr4plus_bare">
  <include file="lwr4plus.xml"/>

  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <worldbody>
    <light name="top" pos="0.5 0 2.0" dir="0 0 -1"/>
  </worldbody>
</mujoco>
