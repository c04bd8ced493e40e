<?xml version="1.0"?>
<!--
  Tinkerkit Braccio, written for Braccio Twin from the numbers in shared/reference/braccio-facts.md.
  This file is the single source of the arm's numbers: kinematics, the twin, the gateway and the
  firmware header all read it. Units are SI (metres, radians, kilograms, newtons).

  Frames: z up, the table top is z = 0, the base's axis is the world z axis. Every joint at 0 is
  the arm straight up (servo 90 on M1..M5), and at that pose every link frame is parallel to
  the world frame. The arm plane at base 0 is the x-z plane; shoulder, elbow and wrist pitch
  turn about +y, so a positive angle tips the arm towards +x.

  Masses: 792 g in all (the lab report). Servos SR431 62 g (M1..M4), SR311 27 g (M5, M6); each servo is
  counted in the link that carries its body. Inertias are those of the collision shape with the
  link's mass, uniform density; tests/twin/model/urdf_consistency_test.cpp recomputes them.

  Servo calibration: the <braccio:servo> element inside each actuated joint maps servo
  degrees (as Braccio.ServoMovement takes them) to the joint position:
      joint = sign * (servo_deg - zero_deg) * unit,
  unit = pi/180 rad per degree for revolute joints, metres_per_degree for the gripper.
  It lives in this file rather than beside it so that one file carries the whole arm: a
  calibration is meaningless without the joint frames it refers to, and the firmware header
  generator and the twin read one file. urdfdom ignores the namespaced element; the model
  loader reads it with TinyXML (the parser urdfdom itself uses).
  Servo ranges are not restated: they are the joint limits seen through the calibration.
  One arm's servos sit where its horns were seated, not exactly at zero_deg: the gateway's
  config gives that arm's offsets (arm.calibration), which move each zero and, with it, the
  joint limits, while the servo ranges stay the servos'. <braccio:calibration
  max_servo_offset_deg> bounds them, in the gateway and in the firmware: a horn a tooth off on
  the 25-tooth spline is 14.4 degrees, and an arm further off wants its horn re-seated.
  Joint <limit>: effort = stall torque (N m; N for the fingers), velocity = rated no-load speed.
  <braccio:servo acceleration> (rad/s^2, m/s^2 for the fingers): the most the servo's speed
  changes per second, rated speed reached in 50 ms from rest. The datasheets give no figure;
  50 ms is the usual spin-up of a hobby servo's motor and gear train, and it is what the twin's
  servos and the gateway's planner both use.
-->
<robot name="braccio" xmlns:braccio="https://braccio-twin.invalid/urdf/v1">

  <braccio:workspace radius="0.400" cylinder_radius="0.120" cylinder_height="0.220"/>
  <!-- Any collision shape of a link not listed as exempt (those sit on the table), and the
       gripper centre, must stay this far above the table top. -->
  <braccio:floor_guard table_z="0.0" margin="0.003" exempt_links="base_link turntable"/>
  <braccio:calibration max_servo_offset_deg="20"/>

  <link name="base_link">
    <!-- fixed base with the M1 servo inside -->
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.327"/>
      <inertia ixx="0.000444175" ixy="0" ixz="0" iyy="0.000444175" iyz="0" izz="0.00080115"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.04"/></geometry>
    </collision>
  </link>

  <joint name="base" type="revolute">
    <parent link="base_link"/>
    <child link="turntable"/>
    <origin xyz="0 0 0.04" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- servo 0..180; servo up turns the base clockwise seen from above -->
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="1.2748645" velocity="5.235987755982989"/>
    <braccio:servo channel="M1" pin="11" model="SR431" zero_deg="90" sign="-1" acceleration="104.71975511965977"/>
  </joint>

  <link name="turntable">
    <!-- turntable with the M2 (shoulder) servo -->
    <inertial>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <mass value="0.122"/>
      <inertia ixx="8.54e-05" ixy="0" ixz="0" iyy="8.54e-05" iyz="0" izz="0.0001525"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.03"/></geometry>
    </collision>
  </link>

  <joint name="shoulder" type="revolute">
    <parent link="turntable"/>
    <child link="upper_arm"/>
    <!-- shoulder axis 70 mm above the table -->
    <origin xyz="0 0 0.03" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- servo 15..165 -->
    <limit lower="-1.3089969389957472" upper="1.3089969389957472" effort="1.2748645" velocity="5.235987755982989"/>
    <braccio:servo channel="M2" pin="10" model="SR431" zero_deg="90" sign="1" acceleration="104.71975511965977"/>
  </joint>

  <link name="upper_arm">
    <!-- 125 mm, with the M3 (elbow) servo -->
    <inertial>
      <origin xyz="0 0 0.0625" rpy="0 0 0"/>
      <mass value="0.112"/>
      <inertia ixx="0.000169166667" ixy="0" ixz="0" iyy="0.000154233333" iyz="0" izz="3.17333333e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0625" rpy="0 0 0"/>
      <geometry><box size="0.03 0.05 0.125"/></geometry>
    </collision>
  </link>

  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0 0 0.125" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- servo 0..180 -->
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="1.2748645" velocity="5.235987755982989"/>
    <braccio:servo channel="M3" pin="9" model="SR431" zero_deg="90" sign="1" acceleration="104.71975511965977"/>
  </joint>

  <link name="forearm">
    <!-- 125 mm, with the M4 (wrist pitch) servo -->
    <inertial>
      <origin xyz="0 0 0.0625" rpy="0 0 0"/>
      <mass value="0.102"/>
      <inertia ixx="0.0001540625" ixy="0" ixz="0" iyy="0.0001404625" iyz="0" izz="2.89e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.0625" rpy="0 0 0"/>
      <geometry><box size="0.03 0.05 0.125"/></geometry>
    </collision>
  </link>

  <joint name="wrist_pitch" type="revolute">
    <parent link="forearm"/>
    <child link="wrist"/>
    <origin xyz="0 0 0.125" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <!-- servo 0..180 -->
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="1.2748645" velocity="5.235987755982989"/>
    <braccio:servo channel="M4" pin="6" model="SR431" zero_deg="90" sign="1" acceleration="104.71975511965977"/>
  </joint>

  <link name="wrist">
    <!-- wrist bracket with the M5 (wrist roll) servo -->
    <inertial>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <mass value="0.052"/>
      <inertia ixx="2.25333333e-05" ixy="0" ixz="0" iyy="1.95e-05" iyz="0" izz="1.08333333e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.03" rpy="0 0 0"/>
      <geometry><box size="0.03 0.04 0.06"/></geometry>
    </collision>
  </link>

  <joint name="wrist_roll" type="revolute">
    <parent link="wrist"/>
    <child link="hand"/>
    <origin xyz="0 0 0.06" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <!-- servo 0..180; at servo 90 the fingers close along the arm plane's normal (y at base 0) -->
    <limit lower="-1.5707963267948966" upper="1.5707963267948966" effort="0.34323275" velocity="8.028514559173916"/>
    <braccio:servo channel="M5" pin="5" model="SR311" zero_deg="90" sign="1" acceleration="160.5702911834783"/>
  </joint>

  <link name="hand">
    <!-- palm with the M6 (gripper) servo -->
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="0.057"/>
      <inertia ixx="5.9375e-05" ixy="0" ixz="0" iyy="5.51e-05" iyz="0" izz="1.9475e-05"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <geometry><box size="0.04 0.05 0.10"/></geometry>
    </collision>
  </link>

  <!-- The gripper: two fingers on one gear, modelled as prismatic pads that slide along the
       hand's y axis. Position = distance of each pad's inner face from the centre line, so the
       opening is twice the position: 0 (servo 73, closed) to 90 mm (servo 10, open).
       Effort: the SR311's 0.343 N m stall torque on a finger lever of about 70 mm. -->
  <joint name="gripper" type="prismatic">
    <parent link="hand"/>
    <child link="finger_left"/>
    <origin xyz="0 0.004 0.1185" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.045" effort="4.9" velocity="0.32857142857142857"/>
    <braccio:servo channel="M6" pin="3" model="SR311" zero_deg="73" sign="-1" metres_per_degree="0.0007142857142857143" acceleration="6.571428571428571"/>
  </joint>

  <link name="finger_left">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.010"/>
      <inertia ixx="1.19416667e-06" ixy="0" ixz="0" iyy="1.47416667e-06" iyz="0" izz="3.86666667e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.008 0.037"/></geometry>
    </collision>
  </link>

  <joint name="gripper_mirror" type="prismatic">
    <parent link="hand"/>
    <child link="finger_right"/>
    <origin xyz="0 -0.004 0.1185" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.045" effort="4.9" velocity="0.32857142857142857"/>
    <mimic joint="gripper" multiplier="1" offset="0"/>
  </joint>

  <link name="finger_right">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.010"/>
      <inertia ixx="1.19416667e-06" ixy="0" ixz="0" iyy="1.47416667e-06" iyz="0" izz="3.86666667e-07"/>
    </inertial>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><box size="0.02 0.008 0.037"/></geometry>
    </collision>
  </link>

  <!-- Frames with no body. The gripper centre is 185 mm from the wrist pitch axis. -->
  <joint name="gripper_centre_joint" type="fixed">
    <parent link="hand"/>
    <child link="gripper_centre"/>
    <origin xyz="0 0 0.125" rpy="0 0 0"/>
  </joint>
  <link name="gripper_centre"/>

  <joint name="finger_left_tip_joint" type="fixed">
    <parent link="finger_left"/>
    <child link="finger_left_tip"/>
    <origin xyz="0 0 0.0185" rpy="0 0 0"/>
  </joint>
  <link name="finger_left_tip"/>

  <joint name="finger_right_tip_joint" type="fixed">
    <parent link="finger_right"/>
    <child link="finger_right_tip"/>
    <origin xyz="0 0 0.0185" rpy="0 0 0"/>
  </joint>
  <link name="finger_right_tip"/>
</robot>
