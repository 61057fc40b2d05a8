<!--
  KUKA LBR iiwa 14 R820-like 7-DoF arm: MJCF model for hqp-bench, the testbench's second arm.

  Written for this project from the published figures collected in ../shared/NOTES.md §7
  (no existing model file was copied):
    * kinematics: every joint rotates about its body's local z; body offsets from the parent
      and their rotations (quaternions w x y z, normalised by MuJoCo) as published; the
      flange is 0.045 m along link 7's z (site `ee`, no tool mounted).
    * joint ranges ±170, ±120, ±170, ±120, ±170, ±120, ±175 deg and torque limits 320, 320,
      176, 176, 110, 40, 40 N m (actuator ctrlrange): KUKA's published figures.
    * link masses, centres of mass and diagonal inertias: the published figures (inertia about
      the CoM, axes of the link frame).
  Not in the published data (own choices, for the same reason as in panda.xml: a stable
  stiff 2 kHz loop, and a real drive's reflected rotor inertia): joint damping 0.2 N m s/rad
  and armature 0.1 kg m^2 on joints 1-4, 0.1 and 0.05 on joints 5-7. frictionloss 0 (no
  identified friction for this arm: plant.friction is refused). Collision capsules: own
  approximation of the link volumes (radius 0.06-0.075 m), one or two per link.

  Joint, body and site names follow panda.xml (joint1..7, link0..7, ee, keyframe `ready`), so
  the shipped scenarios' names resolve on either arm. Units: SI, angles in radians.
  Contact bits as in panda.xml: arm links contype 1 / conaffinity 3, the static base 1 / 1,
  the floor 2 / 2; adjacent bodies are excluded.
-->
<mujoco model="iiwa14">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0005" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <joint type="hinge" axis="0 0 1" limited="true" frictionloss="0"/>
    <geom type="capsule" contype="1" conaffinity="3" condim="3" group="0"
          rgba="0.93 0.47 0.1 1"/>
    <motor gear="1" ctrllimited="true"/>
    <default class="big">
      <joint damping="0.2" armature="0.1"/>
    </default>
    <default class="small">
      <joint damping="0.1" armature="0.05"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" contype="2" conaffinity="2"
          rgba="0.35 0.38 0.42 1"/>

    <!-- Base: static, welded to the world (its inertial has no effect on the dynamics). -->
    <body name="link0" pos="0 0 0">
      <inertial pos="-0.1 0 0.07" mass="5" diaginertia="0.05 0.06 0.03"/>
      <geom name="link0_c0" fromto="0 0 0.03 0 0 0.12" size="0.09" contype="1" conaffinity="1"
            rgba="0.3 0.3 0.32 1"/>

      <body name="link1" pos="0 0 0.1575">
        <joint name="joint1" class="big" range="-2.96706 2.96706"/>
        <inertial pos="0 -0.03 0.12" mass="5.76" diaginertia="0.0333 0.033 0.0123"/>
        <!-- column from joint 1 up to the joint-2 housing (joint 2 at z 0.2025) -->
        <geom name="link1_c0" fromto="0 0 0.02 0 0 0.13" size="0.075"/>

        <body name="link2" pos="0 0 0.2025" quat="0 0 1 1">
          <joint name="joint2" class="big" range="-2.0944 2.0944"/>
          <inertial pos="0.0003 0.059 0.042" mass="6.35" diaginertia="0.0305 0.0304 0.011"/>
          <!-- from the joint-2 axis along +y towards joint 3 (at y 0.2045) -->
          <geom name="link2_c0" fromto="0 0.03 0.02 0 0.15 0.02" size="0.07"/>

          <body name="link3" pos="0 0.2045 0" quat="0 0 1 1">
            <joint name="joint3" class="big" range="-2.96706 2.96706"/>
            <inertial pos="0 0.03 0.13" mass="3.5" diaginertia="0.025 0.0238 0.0076"/>
            <!-- upper arm along +z to the elbow (joint 4 at z 0.2155) -->
            <geom name="link3_c0" fromto="0 0 0.03 0 0 0.15" size="0.07"/>

            <body name="link4" pos="0 0 0.2155" quat="1 1 0 0">
              <joint name="joint4" class="big" range="-2.0944 2.0944"/>
              <inertial pos="0 0.067 0.034" mass="3.5" diaginertia="0.017 0.0164 0.006"/>
              <!-- elbow along +y towards joint 5 (at y 0.1845) -->
              <geom name="link4_c0" fromto="0 0.03 0.02 0 0.13 0.02" size="0.065"/>

              <body name="link5" pos="0 0.1845 0" quat="0 0 1 1">
                <joint name="joint5" class="small" range="-2.96706 2.96706"/>
                <inertial pos="0.0001 0.021 0.076" mass="3.5" diaginertia="0.01 0.0087 0.00449"/>
                <!-- forearm along +z, ending below the wrist (joint 6 at z 0.2155), so that the flange
                     (0.081 m beyond the joint-6 axis) clears it at any q6 within the range -->
                <geom name="link5_c0" fromto="0 0 0.03 0 0 0.085" size="0.065"/>

                <body name="link6" pos="0 0 0.2155" quat="1 1 0 0">
                  <joint name="joint6" class="small" range="-2.0944 2.0944"/>
                  <inertial pos="0 0.0006 0.0004" mass="1.8" diaginertia="0.0049 0.0047 0.0036"/>
                  <!-- wrist housing around the joint-6 axis -->
                  <geom name="link6_c0" fromto="0 0 -0.03 0 0 0.03" size="0.06"/>

                  <body name="link7" pos="0 0.081 0" quat="0 0 1 1">
                    <joint name="joint7" class="small" range="-3.05433 3.05433"/>
                    <inertial pos="0 0 0.02" mass="1.2" diaginertia="0.001 0.001 0.001"/>
                    <!-- flange carrier along +z up to the flange -->
                    <geom name="link7_c0" fromto="0 0 0.0 0 0 0.02" size="0.045"/>
                    <site name="ee" pos="0 0 0.045" size="0.01" rgba="1 0.2 0.2 1"/>
                  </body>
                </body>
              </body>
            </body>
          </body>
        </body>
      </body>
    </body>
  </worldbody>

  <contact>
    <exclude body1="link0" body2="link1"/>
    <exclude body1="link1" body2="link2"/>
    <exclude body1="link2" body2="link3"/>
    <exclude body1="link3" body2="link4"/>
    <exclude body1="link4" body2="link5"/>
    <exclude body1="link5" body2="link6"/>
    <exclude body1="link6" body2="link7"/>
  </contact>

  <actuator>
    <motor name="actuator1" joint="joint1" ctrlrange="-320 320"/>
    <motor name="actuator2" joint="joint2" ctrlrange="-320 320"/>
    <motor name="actuator3" joint="joint3" ctrlrange="-176 176"/>
    <motor name="actuator4" joint="joint4" ctrlrange="-176 176"/>
    <motor name="actuator5" joint="joint5" ctrlrange="-110 110"/>
    <motor name="actuator6" joint="joint6" ctrlrange="-40 40"/>
    <motor name="actuator7" joint="joint7" ctrlrange="-40 40"/>
  </actuator>

  <keyframe>
    <!-- `ready` (the shipped scenarios start from it, as on the Panda): (0, 40, 0, -80, 0, 60, 0)
         deg, the flange pointing down, manipulability 0.131. Not the common home pose below:
         there q6 = 0 puts axes 5 and 7 in line, so the null space of a 6-D EE task is exactly
         the q5 = -q7 counter-rotation; with EE < joints 1, 4 < posture (swap3's second stack)
         that motion grew to 2.5 rad/s on joint 5 in 9 ms (velocity reflex), measured. -->
    <key name="ready" qpos="0 0.698131701 0 -1.396263402 0 1.047197551 0"/>
    <key name="home" qpos="0 0.785398163 0 -1.570796327 0 0 0"/>
  </keyframe>
</mujoco>
