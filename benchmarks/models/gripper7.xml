<mujoco model="gripper7">
  <compiler angle="radian"/>
  <worldbody>
    <body name="base">
      <geom type="cylinder" size="0.07 0.06" pos="0 0 0.06"/>
      <body name="link1" pos="0 0 0.12">
        <joint name="j1" axis="0 0 1" range="-2.9 2.9"/>
        <geom type="cylinder" size="0.06 0.05" pos="0 0 0.05"/>
        <body name="link2" pos="0 0 0.15">
          <joint name="j2" axis="0 1 0" range="-2.0 2.0" ref="0.4"/>
          <geom type="sphere" size="0.06"/>
          <geom type="capsule" fromto="0 0 0.07 0 0 0.25" size="0.045"/>
          <body name="link3" pos="0 0 0.32">
            <joint name="j3" axis="0 0 1" range="-2.9 2.9"/>
            <geom type="cylinder" size="0.045 0.05" pos="0 0 0.05"/>
            <body name="link4" pos="0 0 0.15">
              <joint name="j4" axis="0 1 0" range="-2.2 2.2" ref="-0.5"/>
              <geom type="sphere" size="0.05"/>
              <geom type="capsule" fromto="0 0 0.06 0 0 0.22" size="0.04"/>
              <body name="link5" pos="0 0 0.29">
                <joint name="j5" axis="0 0 1" range="-2.9 2.9" ref="1.0"/>
                <geom type="cylinder" size="0.04 0.04" pos="0 0 0.04"/>
                <body name="link6" pos="0 0 0.12">
                  <joint name="j6" axis="0 1 0" range="-2.0 2.0"/>
                  <geom type="sphere" size="0.04"/>
                  <geom type="capsule" fromto="0 0 0.05 0 0 0.09" size="0.035"/>
                  <body name="link7" pos="0 0 0.14">
                    <joint name="j7" axis="0 0 1"/>
                    <geom type="ellipsoid" size="0.045 0.045 0.02" pos="0 0 0.02"/>
                    <body name="hand" pos="0 0 0.045">
                      <geom type="box" size="0.05 0.02 0.015" pos="0 0 0.015"/>
                      <body name="finger_l" pos="0.025 0 0.03">
                        <joint name="finger_l" type="slide" axis="1 0 0" range="-0.02 0.02"/>
                        <geom type="box" size="0.006 0.012 0.025" pos="0 0 0.025"/>
                      </body>
                      <body name="finger_r" pos="-0.025 0 0.03">
                        <joint name="finger_r" type="slide" axis="-1 0 0" range="-0.02 0.02" ref="0.005"/>
                        <geom type="box" size="0.006 0.012 0.025" pos="0 0 0.025"/>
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
  <equality>
    <joint name="fingers" joint1="finger_l" joint2="finger_r"/>
  </equality>
</mujoco>
