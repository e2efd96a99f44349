# A test biped for the loaders' frame handling (tests/data/robots/make_robots.py make_frames):
# every leg joint origin turned by rpy="3.14159 0 1.5708" and compensated, three collision boxes
# and two visuals per foot, full inertia tensors in turned inertial frames on thighs and feet.
# Only for loader tests (no walking test).
name: frames
urdf: frames.urdf
base_link: pelvis
imu: {frame: imu}
legs:
  left: [l_hip_yaw, l_hip_roll, l_hip_pitch, l_knee, l_ankle_pitch, l_ankle_roll]
  right: [r_hip_yaw, r_hip_roll, r_hip_pitch, r_knee, r_ankle_pitch, r_ankle_roll]
upper_body: []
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
