# A test biped (tests/data/robots/make_robots.py), 33.1 kg, 5-joint legs without hip yaw, mimic
# joints: elbows driven by the shoulders, a gripper finger mirroring the other (not listed below:
# a mimic joint follows its leader and joins the upper body by itself).
name: strider
urdf: strider.urdf
base_link: pelvis
imu: {frame: imu}
controller: strider_limits.yaml   # no hip yaw: cannot turn (walk.max_wz_rad_s 0)
legs:
  left: [l_hip_roll, l_hip_pitch, l_knee, l_ankle_pitch, l_ankle_roll]
  right: [r_hip_roll, r_hip_pitch, r_knee, r_ankle_pitch, r_ankle_roll]
upper_body: [torso_yaw, r_shoulder, l_shoulder, r_grip]
feet:
  left: {link: l_foot, sole_frame: l_sole}
  right: {link: r_foot, sole_frame: r_sole}
sole: {x_min: -0.08, x_max: 0.14, y_min: -0.055, y_max: 0.055}
nominal_posture:
  l_hip_pitch: -0.35
  l_knee: 0.70
  l_ankle_pitch: -0.35
  r_hip_pitch: -0.35
  r_knee: 0.70
  r_ankle_pitch: -0.35
