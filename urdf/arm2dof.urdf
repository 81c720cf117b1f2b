<?xml version="1.0"?>
<!--
  arm2dof: the seed paper's articulated arm as a planar 2R in the vertical world x-z plane.

  Frames and conventions
    World: z up, gravity -z (Pinocchio's default 9.81 m/s^2). The shoulder axis passes through the
    world origin, so the paper's planar coordinates (x, y) are world (x, z).
    Both joint axes are (0, -1, 0): a positive angle turns the arm from +x toward +z.
    At q = 0 the arm lies straight along +x. Each link frame has its origin on the joint axis, local x
    along the link and local y parallel to the joint axes.
    Upper arm l1 = 0.5 m (shoulder axis to elbow axis), forearm l2 = 0.3 m (elbow axis to tool0).

  Paper data: upper arm 500 mm, +-120 deg, 30 deg/s; forearm 300 mm, +-90 deg, 30 deg/s; payload 20 kg;
  joint 1 through a planetary gear reducer, joint 2 through a two-stage synchronous belt.
  Masses, inertias, motors and gears are not in the paper; the values below are a plausible
  construction, each derived in the comments so that it can be recomputed.

  Construction
    Structure: aluminium 6061-T6 rectangular tube, density rho = 2700 kg/m^3.
    A tube of length L along x (from x0 to x0 + L), outer section b (along y) x h (along z),
    wall t, inner section bi = b - 2t, hi = h - 2t, is a solid box minus the inner box:
      mo = rho L b h,  mi = rho L bi hi,  m = mo - mi
      Ixx = [mo (b^2 + h^2) - mi (bi^2 + hi^2)] / 12
      Iyy = [mo (L^2 + h^2) - mi (L^2 + hi^2)] / 12
      Izz = [mo (L^2 + b^2) - mi (L^2 + bi^2)] / 12        (about the tube's own centroid)
    A solid cylinder of mass m, radius r, width w with its axis along y:
      Iyy = m r^2 / 2,  Ixx = Izz = m (3 r^2 + w^2) / 12
    A solid disc of radius r, thickness t with its axis along x: m = rho pi r^2 t,
      Ixx = m r^2 / 2,  Iyy = Izz = m (3 r^2 + t^2) / 12
    Parts lie on the link's x axis, so combining them about the link COM c = sum(m_i x_i) / sum(m_i)
    (parallel-axis theorem, offsets d_i = x_i - c along x only):
      Ixx = sum(Ixx_i),  Iyy = sum(Iyy_i + m_i d_i^2),  Izz = sum(Izz_i + m_i d_i^2),
      and all products of inertia are zero.

  Drives (effort = continuous output torque = motor rated torque x ratio x efficiency)
    Joint 1 (shoulder): 1 kW AC servo motor, 80 mm flange, rated 3.18 N m (peak 9.54 N m), 3000 rpm,
      on the fixed base, through a two-stage planetary reducer 100:1, efficiency 0.90:
      3.18 x 100 x 0.90 = 286.2 N m. The motor and reducer housing do not move with the arm.
    Joint 2 (elbow): 750 W AC servo motor, 80 mm flange, rated 2.39 N m (peak 7.16 N m), 3000 rpm,
      mounted in the elbow housing on the upper arm, through a two-stage synchronous (timing) belt
      6:1 x 7:1 = 42:1, efficiency 0.95 per stage: 2.39 x 42 x 0.95^2 = 90.59 N m.
    Static gravity load at full horizontal reach (q = 0) with the 20 kg payload at tool0:
      shoulder 9.81 x (5.89 x 0.4197793 + 1.101491 x 0.6977556 + 20 x 0.8) = 188.75 N m
               (the payload alone: 20 x 9.81 x 0.8 = 156.96 N m), margin 286.2 / 188.75 = 1.52;
      elbow    9.81 x (1.101491 x 0.1977556 + 20 x 0.3) = 61.00 N m, margin 90.59 / 61.00 = 1.49.
    The 30 deg/s joint speed needs 500 rpm (joint 1) and 210 rpm (joint 2) at the motors, well
    below their rated 3000 rpm, so a relaxed speed limit can still be driven.
    Rotor inertia reflected through the gears (armature) and joint friction are not modelled
    (URDF has no armature field; damping and friction are 0 below).
-->
<robot name="arm2dof">

  <!-- Colours of the visual geometry (the 3D view only: visuals do not enter the dynamics). -->
  <material name="pedestal"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="tube"><color rgba="0.80 0.82 0.85 1"/></material>
  <material name="drive"><color rgba="0.15 0.35 0.70 1"/></material>
  <material name="flange"><color rgba="0.90 0.55 0.10 1"/></material>

  <!-- Fixed base (pedestal top). It does not move, so it carries no inertia.
       Visuals: a pedestal column r = 0.07 m below the shoulder (0.5 m tall) and the shoulder
       drive, a cylinder r = 0.07 m, w = 0.16 m on the shoulder axis (y). -->
  <link name="base_link">
    <visual>
      <origin xyz="0 0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.5"/></geometry>
      <material name="pedestal"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.07" length="0.16"/></geometry>
      <material name="drive"/>
    </visual>
  </link>

  <!-- Joint 1, shoulder: at the world origin, axis (0, -1, 0).
       Limits: +-120 deg = +-2.094395 rad; 30 deg/s = 0.5235988 rad/s; effort 286.2 N m (see Drives). -->
  <joint name="shoulder" type="revolute">
    <parent link="base_link"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.094395" upper="2.094395" velocity="0.5235988" effort="286.2"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <!-- Upper arm, 0.5 m, two parts:
       (a) tube 100 x 50 x 5 mm (h = 0.100 along z, b = 0.050 along y, t = 0.005), x in [0, 0.5]:
           m = 2700 x 0.5 x (0.05 x 0.1 - 0.04 x 0.09) = 1.89 kg at x = 0.25;
           own Ixx = 0.00310275, Iyy = 0.0417195, Izz = 0.04013325 kg m^2.
       (b) elbow drive (750 W motor 2.5 kg + two belt stages, pulleys, shaft, bearings and housing
           1.5 kg) lumped as a solid cylinder m = 4.0 kg, r = 0.06 m, w = 0.15 m, axis along y,
           centred on the elbow axis x = 0.5: Iyy = 0.0072, Ixx = Izz = 0.0111 kg m^2.
       Total m = 5.89 kg, COM x = (1.89 x 0.25 + 4.0 x 0.5) / 5.89 = 0.4197793 m;
       Ixx = 0.00310275 + 0.0111 = 0.01420275;
       Iyy = 0.0417195 + 1.89 x (0.25 - c)^2 + 0.0072 + 4.0 x (0.5 - c)^2 = 0.1291402;
       Izz = 0.04013325 + 1.89 x (0.25 - c)^2 + 0.0111 + 4.0 x (0.5 - c)^2 = 0.131454 kg m^2. -->
  <link name="upper_arm">
    <!-- Visuals: the tube (a) as a 0.5 x 0.05 x 0.1 m box and the elbow drive (b) as its cylinder. -->
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.5 0.05 0.1"/></geometry>
      <material name="tube"/>
    </visual>
    <visual>
      <origin xyz="0.5 0 0" rpy="1.5707963 0 0"/>
      <geometry><cylinder radius="0.06" length="0.15"/></geometry>
      <material name="drive"/>
    </visual>
    <inertial>
      <origin xyz="0.4197793 0 0" rpy="0 0 0"/>
      <mass value="5.89"/>
      <inertia ixx="0.01420275" ixy="0" ixz="0" iyy="0.1291402" iyz="0" izz="0.131454"/>
    </inertial>
  </link>

  <!-- Joint 2, elbow: 0.5 m along the upper arm's x, axis (0, -1, 0).
       Limits: +-90 deg = +-1.570796 rad; 30 deg/s = 0.5235988 rad/s; effort 90.59 N m (see Drives). -->
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.570796" upper="1.570796" velocity="0.5235988" effort="90.59"/>
    <dynamics damping="0" friction="0"/>
  </joint>

  <!-- Forearm, 0.3 m, two parts:
       (a) tube 80 x 40 x 4 mm (h = 0.080 along z, b = 0.040 along y, t = 0.004), x in [0, 0.28]:
           m = 2700 x 0.28 x (0.04 x 0.08 - 0.032 x 0.072) = 0.677376 kg at x = 0.14;
           own Ixx = 0.0007117, Iyy = 0.0049633, Izz = 0.00459945 kg m^2.
       (b) tool flange, solid aluminium disc r = 0.05 m, t = 0.02 m, axis along x, x in [0.28, 0.30]:
           m = 2700 x pi x 0.05^2 x 0.02 = 0.424115 kg at x = 0.29;
           own Ixx = 0.00053014, Iyy = Izz = 0.00027921 kg m^2.
       Total m = 1.101491 kg, COM x = (0.677376 x 0.14 + 0.424115 x 0.29) / 1.101491 = 0.1977556 m;
       Ixx = 0.0007117 + 0.00053014 = 0.00124184;
       Iyy = 0.0049633 + 0.677376 x (0.14 - c)^2 + 0.00027921 + 0.424115 x (0.29 - c)^2 = 0.01111084;
       Izz = 0.00459945 + 0.677376 x (0.14 - c)^2 + 0.00027921 + 0.424115 x (0.29 - c)^2
           = 0.01074699 kg m^2. -->
  <link name="forearm">
    <!-- Visuals: the tube (a) as a 0.28 x 0.04 x 0.08 m box and the flange disc (b) on the x axis. -->
    <visual>
      <origin xyz="0.14 0 0" rpy="0 0 0"/>
      <geometry><box size="0.28 0.04 0.08"/></geometry>
      <material name="tube"/>
    </visual>
    <visual>
      <origin xyz="0.29 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.05" length="0.02"/></geometry>
      <material name="flange"/>
    </visual>
    <inertial>
      <origin xyz="0.1977556 0 0" rpy="0 0 0"/>
      <mass value="1.101491"/>
      <inertia ixx="0.00124184" ixy="0" ixz="0" iyy="0.01111084" iyz="0" izz="0.01074699"/>
    </inertial>
  </link>

  <!-- End-effector frame at the forearm tip (flange face), 0.3 m along the forearm's x.
       It is fixed to the forearm, so it needs no inertia of its own; a payload is added here
       (Robot.load(..., payload_kg=...)). -->
  <joint name="tool0_fixed" type="fixed">
    <parent link="forearm"/>
    <child link="tool0"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tool0"/>

</robot>
