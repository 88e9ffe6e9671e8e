<?xml version="1.0"?>
<!--
  Crazyflie 2.1-like quadrotor in X configuration, written for this project.
  Physical and aerodynamic coefficients (skysim reads them from <skysim_properties>;
  PyBullet ignores that element and reads mass and inertia from <inertial>):
  - mass 0.027 kg, motor arm 0.0397 m (motors at +-0.028, +-0.028 m), inertia
    ixx = iyy = 1.4e-5, izz = 2.17e-5 kg m^2: public CF2X model used by PyBullet drone
    simulators (Luis & Le Ny, "Design of a trajectory tracking controller for a nanoquadcopter",
    2016, system identification of the Crazyflie 2.0).
  - kf = 3.16e-10 N/rpm^2, km = 7.94e-12 N m/rpm^2, prop radius 0.0231 m, thrust-to-weight
    2.25: same source.
  - PWM (16 bit) to rpm: rpm = 0.2685 PWM + 4070.3, PWM 20000..65535: Crazyflie firmware
    and thrust-stand identification (Forster, "System identification of the Crazyflie 2.0", 2015).
  - rotor-induced body drag k_xy = 9.1785e-7, k_z = 10.311e-7 N s/(m rad): same identification.
  - parasitic quadratic drag Cd 3.0 on a frontal area 4e-4 m^2, motor time constant 0.01 s:
    values used by public wind-capable PyBullet simulators of this airframe.
  Rotor aerodynamics (skysim.vehicle.rotor):
  - figure_of_merit 0.40: FM = v_h / (c_Q Omega) for one rotor at hover, with c_Q = 0.005964552 m
    the measured torque-to-thrust ratio (Foerster 2015, the THRUST2TORQUE of crazyflie-firmware)
    and v_h = 4.0 m/s at 0.066 N. Bitcraze's thrust stand (crazyflie-firmware docs,
    pwm-to-thrust) needs about 16.7 krpm for 27 g, giving FM 0.38; the kf above gives 14.5 krpm
    and FM 0.44. The middle, 0.40, is the low-Reynolds-number value expected of a 46 mm
    propeller (full-size rotors reach 0.7-0.8).
  - induced_power_factor 1.15 (kappa: induced power over ideal momentum-theory power) and
    profile_power_k 4.65 (profile power grows as 1 + K mu^2 in edgewise flow, the torque and
    H-force parts together): Leishman, Principles of Helicopter Aerodynamics, 2nd ed. 2006,
    ch. 3 and 5. The induced share of hover shaft power is kappa * FM = 0.46.
  - ground_effect_min_height_radii 0.5: the Cheeseman-Bennett image-rotor ratio
    1 / (1 - (R / 4z)^2) (Cheeseman and Bennett, ARC Reports and Memoranda 3021, 1955) diverges at z = R/4 and
    overstates the gain below about half a radius, so it is held at its z = R/2 value (1.33);
    a modelling limit, not a measurement. The rotor plane is taken at the top of the body box.
  - wake_spread_half_angle_deg 10 and wake_core_length_diameters 5.8: the rotor wake leaves as
    a round free jet; its half-velocity radius grows as 0.094 x and its centreline decays as
    U0 / Uc = x / (5.8 d) (Pope, Turbulent Flows, 2000, sec. 5.1; Hussein, Capp and George
    1994). With skysim.world.wind.FanWind's (1 - (r/R)^2)^2 profile, which is half at 0.541 R,
    the jet's edge grows at 0.094 / 0.541 = 0.174, a 9.9 deg half-angle.
  Load with URDF_USE_INERTIA_FROM_FILE so Bullet keeps the inertia below.
-->
<robot name="cf21x">
  <skysim_properties
      arm_m="0.0397"
      kf="3.16e-10"
      km="7.94e-12"
      prop_radius_m="0.0231"
      thrust_to_weight="2.25"
      pwm_to_rpm_slope="0.2685"
      pwm_to_rpm_offset="4070.3"
      pwm_min="20000"
      pwm_max="65535"
      motor_tau_s="0.01"
      rotor_drag_xy="9.1785e-7"
      rotor_drag_z="10.311e-7"
      parasitic_cd="3.0"
      parasitic_area_m2="4e-4"
      max_payload_g="15"
      figure_of_merit="0.40"
      induced_power_factor="1.15"
      profile_power_k="4.65"
      ground_effect_min_height_radii="0.5"
      wake_spread_half_angle_deg="10.0"
      wake_core_length_diameters="5.8"
  />
  <link name="base_link">
    <inertial>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <mass value="0.027"/>
      <inertia ixx="1.4e-5" ixy="0.0" ixz="0.0" iyy="1.4e-5" iyz="0.0" izz="2.17e-5"/>
    </inertial>
    <visual>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <geometry><box size="0.092 0.092 0.02"/></geometry>
      <material name="grey"><color rgba="0.5 0.5 0.5 1"/></material>
    </visual>
    <collision>
      <origin rpy="0 0 0" xyz="0 0 0"/>
      <geometry><box size="0.092 0.092 0.02"/></geometry>
    </collision>
  </link>
</robot>
