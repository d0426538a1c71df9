"""The two-joint planar arm whose MJCF the robot-file tests build: its
option attributes, joints, a branch and its actuators are filled in per test
(``ARM.format(option=..., joint1=..., joint2=..., branch=..., actuators=...)``)."""

ARM = """
<mujoco>
  <compiler angle="radian"/>
  <option timestep="0.01"{option}/>
  <worldbody>
    <body name="base">
      <body name="link1" pos="0 0 0.1">
        {joint1}
        <geom type="capsule" fromto="0 0 0 0.3 0 0" size="0.02" mass="1"/>
        <body name="link2" pos="0.3 0 0">
          {joint2}
          <geom type="capsule" fromto="0 0 0 0.25 0 0" size="0.02" mass="0.5"/>
          <site name="tool" pos="0.25 0 0"/>
        </body>
      </body>
      {branch}
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>
"""
