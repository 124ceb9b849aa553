<!-- The soda_bench robot: a 0.2 m radius differential-drive disk with two driven wheels and two
     passive casters, on a floor. soda_bench/envs/mjcf.py adds the maze walls, the goal marker,
     the top-down camera and the 180 rangefinder beams to this file; it loads on its own too.

     Contact channels (contype/conaffinity bits): 1 = wheels and casters with the floor,
     2 = the chassis with the walls. The chassis collision geom is a sphere whose equator lies at
     the beam height, so its contact with a vertical wall is exactly the disk-wall contact. -->
<mujoco model="soda_robot">
  <compiler angle="degree" autolimits="true"/>
  <option timestep="0.005" integrator="implicitfast"/>
  <visual>
    <global offwidth="1280" offheight="1280"/>
    <headlight ambient="0.5 0.5 0.5" diffuse="0.5 0.5 0.5"/>
    <map znear="0.01"/>
    <rgba rangefinder="1 0.2 0.2 0.35"/>
  </visual>
  <default>
    <default class="wheel">
      <geom type="cylinder" size="0.04 0.012" euler="90 0 0" contype="1" conaffinity="1"
            condim="3" priority="1" friction="1.2 0.01 0.001" rgba="0.15 0.15 0.15 1" mass="0.2"/>
    </default>
    <default class="caster">
      <geom type="sphere" size="0.02" contype="1" conaffinity="1" condim="1" priority="1"
            rgba="0.4 0.4 0.4 1" mass="0.05"/>
    </default>
  </default>
  <worldbody>
    <geom name="floor" type="plane" size="0 0 0.05" contype="1" conaffinity="1" rgba="0.92 0.92 0.88 1"/>
    <body name="robot" pos="0 0 0">
      <freejoint name="root"/>
      <!-- A low centre of mass (batteries, motors) keeps the robot from tipping when it brakes. -->
      <inertial pos="0 0 0.06" mass="4" diaginertia="0.045 0.045 0.08"/>
      <!-- Collision geom (group 3, hidden): exact disk of radius 0.2 at the beam height 0.25. -->
      <geom name="chassis" type="sphere" size="0.2" pos="0 0 0.25" contype="2" conaffinity="2"
            group="3" rgba="1 0 0 0.2"/>
      <geom name="body_vis" type="cylinder" size="0.2 0.11" pos="0 0 0.16" contype="0" conaffinity="0"
            rgba="0.2 0.4 0.85 1"/>
      <geom name="heading_vis" type="box" size="0.09 0.03 0.005" pos="0.09 0 0.275" contype="0"
            conaffinity="0" rgba="1 0.85 0.1 1"/>
      <geom name="caster_front" class="caster" pos="0.15 0 0.02"/>
      <geom name="caster_rear" class="caster" pos="-0.15 0 0.02"/>
      <body name="wheel_left" pos="0 0.17 0.04">
        <joint name="wheel_left" type="hinge" axis="0 1 0" damping="0.001"/>
        <geom name="wheel_left" class="wheel"/>
      </body>
      <body name="wheel_right" pos="0 -0.17 0.04">
        <joint name="wheel_right" type="hinge" axis="0 1 0" damping="0.001"/>
        <geom name="wheel_right" class="wheel"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity name="wheel_left" joint="wheel_left" kv="0.3" ctrlrange="-20 20"/>
    <velocity name="wheel_right" joint="wheel_right" kv="0.3" ctrlrange="-20 20"/>
  </actuator>
</mujoco>
