<!--
  Basketball (thesis 5.5.5, 6.2.4): the LWR 4+ (lwr4plus.xml) with a ball
  holder (tool_ball_holder.xml, attached at the flange by sim/tasks/scene.py
  in place of the planing tool) throws a ball at a basket in front of it
  (+x of the base frame). The basket's distance from the robot base (120-240
  cm) and its rim height are the task parameters; sim/tasks/basketball.py
  moves body "basket" to them.

  Ball (ESTIMATED, a foam ball): radius 35 mm, 30 g, air drag through
  MuJoCo's fluid model (option density / viscosity; the ellipsoid model on
  the ball geom). Basket: a rim of 16 capsules on a 150 mm circle (inner
  radius ~140 mm), 10 mm tube, which the ball can hit; the net is visual only.
  The robot base stands on a pedestal: the floor is 0.9 m below the base plane.
-->
<mujoco model="lwr4plus_basketball">
  <include file="lwr4plus.xml"/>
  <!-- Semi-implicit Euler, as in scene_ball_in_cup.xml (why: see there). -->
  <option density="1.2" viscosity="1.8e-5" integrator="Euler" jacobian="auto"/>

  <visual>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>

  <worldbody>
    <light name="top" pos="1.0 0 3.0" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="3 2 0.01" pos="1.2 0 -0.9" contype="0" conaffinity="0" rgba="0.45 0.45 0.45 1"/>
    <body name="ball" pos="0 0 1.2">
      <freejoint name="ball"/>
      <geom name="ball" type="sphere" size="0.035" mass="0.03" contype="8" conaffinity="4"
            condim="3" friction="0.5 0.005 0.0001" fluidshape="ellipsoid" rgba="0.95 0.45 0.1 1"/>
      <site name="ball_centre" size="0.003"/>
    </body>
    <body name="basket" pos="1.8 0 0">
      <site name="basket_centre" size="0.005"/>
      <geom name="rim00" type="capsule" size="0.005" fromto="0.1500 0.0000 0 0.1386 0.0574 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim01" type="capsule" size="0.005" fromto="0.1386 0.0574 0 0.1061 0.1061 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim02" type="capsule" size="0.005" fromto="0.1061 0.1061 0 0.0574 0.1386 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim03" type="capsule" size="0.005" fromto="0.0574 0.1386 0 0.0000 0.1500 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim04" type="capsule" size="0.005" fromto="0.0000 0.1500 0 -0.0574 0.1386 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim05" type="capsule" size="0.005" fromto="-0.0574 0.1386 0 -0.1061 0.1061 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim06" type="capsule" size="0.005" fromto="-0.1061 0.1061 0 -0.1386 0.0574 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim07" type="capsule" size="0.005" fromto="-0.1386 0.0574 0 -0.1500 0.0000 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim08" type="capsule" size="0.005" fromto="-0.1500 0.0000 0 -0.1386 -0.0574 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim09" type="capsule" size="0.005" fromto="-0.1386 -0.0574 0 -0.1061 -0.1061 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim10" type="capsule" size="0.005" fromto="-0.1061 -0.1061 0 -0.0574 -0.1386 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim11" type="capsule" size="0.005" fromto="-0.0574 -0.1386 0 0.0000 -0.1500 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim12" type="capsule" size="0.005" fromto="0.0000 -0.1500 0 0.0574 -0.1386 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim13" type="capsule" size="0.005" fromto="0.0574 -0.1386 0 0.1061 -0.1061 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim14" type="capsule" size="0.005" fromto="0.1061 -0.1061 0 0.1386 -0.0574 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="rim15" type="capsule" size="0.005" fromto="0.1386 -0.0574 0 0.1500 0.0000 0" contype="4" conaffinity="8" rgba="0.9 0.3 0.1 1"/>
      <geom name="net" type="cylinder" size="0.12 0.15" pos="0 0 -0.16" contype="0" conaffinity="0" rgba="1 1 1 0.25"/>
    </body>
  </worldbody>

  <sensor>
    <framepos name="seat_pos" objtype="site" objname="tool/seat"/>
  </sensor>
</mujoco>
