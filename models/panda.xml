<!--
  Franka Emika Panda, 7-DoF torque-controlled arm: MJCF model for hqp-bench.

  Written for this project from published data only (no existing Panda model file was
  copied):
    * kinematics: Franka's published modified (Craig) Denavit-Hartenberg table; every
      body frame `linkI` IS DH frame I (joint I rotates about its local z), and the flange
      frame is DH frame 7 shifted 0.107 m along z.
    * joint position limits and joint torque limits: Franka's published Panda limits.
    * link masses, centres of mass and inertia tensors: the identified dynamics of
      C. Gaz, M. Cognetti, A. Oliva, P. Robuffo Giordano, A. De Luca, "Dynamic Identification
      of the Franka Emika Panda Robot With Retrieval of Feasible Parameters Using
      Penalty-Based Optimization", IEEE RA-L 4(4), 2019. CoM in the DH link frame,
      inertia about the CoM with the axes of the DH link frame.
    * hand/flange load: 0.73 kg, CoM (-0.01, 0, 0.03) m in the flange frame (common value).
  Collision capsules: own approximation of the real link volumes (see per-link comments).

  Units: SI throughout (m, kg, kg m^2, s, rad, N m). Angles are radians
  (<compiler angle="radian"/>), quaternions are (w, x, y, z).

  Inertias: all seven Gaz et al. tensors are positive definite and satisfy the triangle
  inequality, and MuJoCo accepts them as published, so none was changed. Remarks:
    * link 1: Ixx = 0.70337 and Iyy = 0.70661 are implausibly large for a ~5 kg, ~0.25 m
      part (a solid cylinder of that size has ~0.03), whichever reference point one assumes
      (moving the reference between the CoM and the frame origin changes them by only
      m (y^2 + z^2) = 0.011). They are nevertheless kept as published: link 1 can only rotate
      about its own z axis (fixed base), so only its Izz = 0.009117 enters the joint-space
      dynamics; Ixx, Iyy, Ixy, Ixz, Iyz of link 1 have no effect on M(q), C, g.
    * link 2: the triangle inequality holds with a margin of only ~2e-6 kg m^2
      (smallest principal moments 0.002734 + 0.028300 vs largest 0.031033): valid, and
      MuJoCo accepts it; do not round these numbers (changing Ixy by 1e-5 already makes
      MuJoCo reject the tensor with "inertia must satisfy A + B >= C").

  Joint damping and armature (not in the identified table): damping 0.2 N m s/rad on
  joints 1-4 and 0.1 on joints 5-7, armature 0.1 kg m^2 on joints 1-4 and 0.05 on 5-7.
  Reason: numerical stability of the stiff 2 kHz loop (the light wrist links 6-7 and the
  hand have tiny inertia about their axes; armature bounds the smallest eigenvalue of M),
  and a real drive does have reflected rotor inertia (of the same order or larger).
  Damping appears in MuJoCo's qfrc_passive, not in qfrc_bias; armature is part of M
  (mj_fullM). Joint friction (frictionloss) is 0 here on purpose: the plant adds the
  identified Gaz et al. friction model itself.

  Contact bits (contype / conaffinity; a pair collides if contype1 & conaffinity2 or
  contype2 & conaffinity1 is non-zero):
    * arm links 1-7 and hand: contype 1, conaffinity 3   (self, obstacles, floor)
    * base link0:             contype 1, conaffinity 1   (self, obstacles; not the floor)
    * floor:                  contype 2, conaffinity 2   (only the moving links)
    * obstacles added by scenarios: use contype 1, conaffinity 1.
  link0 is a static body (no joint) welded to the world, so MuJoCo's parent filter does
  not apply to it: link0-link1 is excluded explicitly, like all adjacent pairs below.
-->
<mujoco model="panda">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.0005" integrator="implicitfast" gravity="0 0 -9.81"/>

  <default>
    <joint type="hinge" axis="0 0 1" limited="true" frictionloss="0"/>
    <geom type="capsule" contype="1" conaffinity="3" condim="3" group="0"
          rgba="0.92 0.92 0.95 1"/>
    <motor gear="1" ctrllimited="true"/>
    <default class="big">
      <joint damping="0.2" armature="0.1"/>
      <motor ctrlrange="-87 87"/>
    </default>
    <default class="small">
      <joint damping="0.1" armature="0.05"/>
      <motor ctrlrange="-12 12"/>
    </default>
  </default>

  <worldbody>
    <light name="top" pos="0 0 3" dir="0 0 -1" directional="true"/>
    <geom name="floor" type="plane" size="2 2 0.05" contype="2" conaffinity="2"
          rgba="0.35 0.38 0.42 1"/>

    <!-- Base: static (no joint), welded to the world. Pedestal around the joint-1 axis
         (z 0 .. ~0.2) and the rear connector housing (-x). -->
    <body name="link0" pos="0 0 0">
      <geom name="link0_c0" fromto="0 0 0.05 0 0 0.14" size="0.08" contype="1" conaffinity="1"
            rgba="0.3 0.3 0.32 1"/>
      <geom name="link0_c1" fromto="-0.10 0 0.05 0 0 0.05" size="0.06" contype="1" conaffinity="1"
            rgba="0.3 0.3 0.32 1"/>

      <!-- DH 1: a=0, d=0.333, alpha=0 -->
      <body name="link1" pos="0 0 0.333">
        <joint name="joint1" class="big" range="-2.8973 2.8973"/>
        <inertial pos="3.875e-3 2.081e-3 -0.04762" mass="4.970684"
                  fullinertia="0.70337 0.70661 9.117e-3 -1.39e-4 6.772e-3 1.9169e-2"/>
        <!-- c0: vertical column of the shoulder; c1: joint-2 motor housing, on the joint-2
             axis (link1 +y), hence invariant under q2 -->
        <geom name="link1_c0" fromto="0 0 -0.19 0 0 -0.07" size="0.07"/>
        <geom name="link1_c1" fromto="0 -0.06 0 0 0.06 0" size="0.075"/>

        <!-- DH 2: a=0, d=0, alpha=-pi/2 -->
        <body name="link2" quat="0.7071067811865476 -0.7071067811865476 0 0">
          <joint name="joint2" class="big" range="-1.7628 1.7628"/>
          <inertial pos="-3.141e-3 -2.872e-2 3.495e-3" mass="0.646926"
                    fullinertia="7.962e-3 2.811e-2 2.5995e-2 -3.925e-3 1.0254e-2 7.04e-4"/>
          <!-- c0: lower upper-arm tube from the shoulder towards joint 3 (along -y) -->
          <geom name="link2_c0" fromto="0 -0.04 0 0 -0.19 0" size="0.065"/>

          <!-- DH 3: a=0, d=0.316, alpha=+pi/2 -->
          <body name="link3" pos="0 -0.316 0" quat="0.7071067811865476 0.7071067811865476 0 0">
            <joint name="joint3" class="big" range="-2.8973 2.8973"/>
            <inertial pos="2.7518e-2 3.9252e-2 -6.6502e-2" mass="3.228604"
                      fullinertia="3.7242e-2 3.6155e-2 1.083e-2 -4.761e-3 -1.1396e-2 -1.2805e-2"/>
            <!-- c0: upper-arm column on the joint-3 axis; c1: elbow (joint-4) housing on the
                 joint-4 axis (x = 0.0825, along link3 y), invariant under q4 -->
            <geom name="link3_c0" fromto="0 0 -0.15 0 0 -0.02" size="0.06"/>
            <geom name="link3_c1" fromto="0.0825 -0.055 0 0.0825 0.055 0" size="0.06"/>

            <!-- DH 4: a=0.0825, d=0, alpha=+pi/2 -->
            <body name="link4" pos="0.0825 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
              <joint name="joint4" class="big" range="-3.0718 -0.0698"/>
              <inertial pos="-5.317e-2 1.04419e-1 2.7454e-2" mass="3.587895"
                        fullinertia="2.5853e-2 1.9552e-2 2.8323e-2 7.796e-3 -1.332e-3 8.641e-3"/>
              <!-- c0: elbow shell from the joint-4 axis to the joint-5 axis (x = -0.0825);
                   c1: start of the forearm along the joint-5 axis (+y) -->
              <geom name="link4_c0" fromto="-0.01 0.02 0 -0.0825 0.06 0" size="0.06"/>
              <geom name="link4_c1" fromto="-0.0825 0.06 0 -0.0825 0.12 0" size="0.06"/>

              <!-- DH 5: a=-0.0825, d=0.384, alpha=-pi/2 -->
              <body name="link5" pos="-0.0825 0.384 0" quat="0.7071067811865476 -0.7071067811865476 0 0">
                <joint name="joint5" class="small" range="-2.8973 2.8973"/>
                <inertial pos="-1.1953e-2 4.1065e-2 -3.8437e-2" mass="1.225946"
                          fullinertia="3.5549e-2 2.9474e-2 8.627e-3 -2.117e-3 -4.037e-3 2.29e-4"/>
                <!-- c0: forearm tube on the joint-5 axis (link5 z points to the wrist);
                     c1: the flat upper forearm, offset towards +y;
                     c2: joint-6 housing on the joint-6 axis (link5 +y) at the wrist -->
                <geom name="link5_c0" fromto="0 0 -0.27 0 0 -0.15" size="0.06"/>
                <geom name="link5_c1" fromto="0 0.035 -0.17 0 0.08 -0.06" size="0.045"/>
                <geom name="link5_c2" fromto="0 0.02 0 0 0.09 0" size="0.05"/>

                <!-- DH 6: a=0, d=0, alpha=+pi/2 -->
                <body name="link6" quat="0.7071067811865476 0.7071067811865476 0 0">
                  <joint name="joint6" class="small" range="-0.0175 3.7525"/>
                  <inertial pos="6.0149e-2 -1.4117e-2 -1.0517e-2" mass="1.666555"
                            fullinertia="1.964e-3 4.354e-3 5.433e-3 1.09e-4 -1.158e-3 3.41e-4"/>
                  <!-- c0: wrist disc around the joint-6 axis; c1: joint-7 housing on the
                       joint-7 axis (x = 0.088, along link6 -y) -->
                  <geom name="link6_c0" fromto="0 0 -0.03 0 0 0.01" size="0.05"/>
                  <geom name="link6_c1" fromto="0.088 -0.01 0 0.088 0.04 0" size="0.05"/>

                  <!-- DH 7: a=0.088, d=0, alpha=+pi/2 -->
                  <body name="link7" pos="0.088 0 0" quat="0.7071067811865476 0.7071067811865476 0 0">
                    <joint name="joint7" class="small" range="-2.8973 2.8973"/>
                    <inertial pos="1.0517e-2 -4.252e-3 6.1597e-2" mass="0.735522"
                              fullinertia="1.2516e-2 1.0027e-2 4.815e-3 -4.28e-4 -1.196e-3 -7.41e-4"/>
                    <!-- c0: flange carrier on the joint-7 axis, up to the flange (z 0.107) -->
                    <geom name="link7_c0" fromto="0 0 0.02 0 0 0.065" size="0.045"/>

                    <!-- Flange frame: DH 7 shifted 0.107 along z, same orientation. -->
                    <body name="hand" pos="0 0 0.107">
                      <!-- 0.73 kg hand; diagonal inertia approximating a 0.2 x 0.06 x 0.08 m box
                           (its +-45 deg mounting about z averaged into Ixx = Iyy). -->
                      <inertial pos="-0.01 0 0.03" mass="0.73" diaginertia="0.0017 0.0017 0.0027"/>
                      <site name="ee" pos="0 0 0" size="0.01" rgba="1 0.2 0.2 1"/>
                      <!-- c0: hand body, its long (finger-travel) axis mounted at -45 deg about the
                           flange z, i.e. along (0.7071, 0.7071, 0); total length ~0.19 m.
                           c1: fingers, up to about the TCP (z ~0.10 beyond the flange). -->
                      <geom name="hand_c0" fromto="-0.0389 -0.0389 0.045 0.0389 0.0389 0.045" size="0.045"/>
                      <geom name="hand_c1" fromto="0 0 0.075 0 0 0.1" size="0.025"/>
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

  <contact>
    <!-- adjacent bodies (their capsules overlap around every joint) -->
    <exclude body1="link0" body2="link1"/>
    <exclude body1="link1" body2="link2"/>
    <exclude body1="link2" body2="link3"/>
    <exclude body1="link3" body2="link4"/>
    <exclude body1="link4" body2="link5"/>
    <exclude body1="link5" body2="link6"/>
    <exclude body1="link6" body2="link7"/>
    <exclude body1="link7" body2="hand"/>
    <!-- link5-link7: the joint-6 housing (link5_c2, on the joint-6 axis) and the flange carrier
         (link7_c0, 0.088 m off that axis) are closer than the sum of their radii for EVERY q6
         (checked on 20,000 random configurations: contact in all of them), as on the real
         arm where link 6 sits between them. Folding the hand back onto the forearm is still
         detected through the link5-hand pair. -->
    <exclude body1="link5" body2="link7"/>
  </contact>

  <actuator>
    <motor name="actuator1" joint="joint1" class="big"/>
    <motor name="actuator2" joint="joint2" class="big"/>
    <motor name="actuator3" joint="joint3" class="big"/>
    <motor name="actuator4" joint="joint4" class="big"/>
    <motor name="actuator5" joint="joint5" class="small"/>
    <motor name="actuator6" joint="joint6" class="small"/>
    <motor name="actuator7" joint="joint7" class="small"/>
  </actuator>

  <keyframe>
    <!-- ready pose (0, -pi/4, 0, -3pi/4, 0, pi/2, pi/4) -->
    <key name="ready" qpos="0 -0.785398163 0 -2.35619449 0 1.570796327 0.785398163"/>
  </keyframe>
</mujoco>
