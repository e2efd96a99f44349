# A test humanoid laid out the way public humanoid URDFs are (tests/data/robots/make_robots.py):
# the loaders' robustness cases in one robot (tests/sim/test_robot_zoo_public_urdf.cpp). Its shin
# collision meshes are not shipped (left out, with a warning); its feet's are, behind package://.
name: quirks
urdf: quirks.urdf
base_link: pelvis                        # fixed to the URDF root base_link
meshes: {paths: [.]}                     # package://quirks_description/meshes/x -> ./meshes/x
imu: {frame: imu_link}
legs:
  left: [l_hip_yaw, l_hip_roll, l_hip_pitch, l_knee, l_ankle_pitch, l_ankle_roll]
  right: [r_hip_yaw, r_hip_roll, r_hip_pitch, r_knee, r_ankle_pitch, r_ankle_roll]
upper_body: [waist_yaw, neck_yaw, neck_pitch, lidar_spin,
             l_shoulder_pitch, l_shoulder_roll, l_shoulder_yaw, l_elbow, l_wrist_yaw,
             l_index_proximal_joint, l_middle_proximal_joint, l_ring_proximal_joint, l_thumb_slide,
             r_shoulder_pitch, r_shoulder_roll, r_shoulder_yaw, r_elbow, r_wrist_yaw,
             r_index_proximal_joint, r_middle_proximal_joint, r_ring_proximal_joint, r_thumb_slide]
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
  l_shoulder_roll: 0.15
  r_shoulder_roll: -0.15
  l_elbow: -0.4
  r_elbow: -0.4
  l_index_proximal_joint: 0.3
  l_middle_proximal_joint: 0.3
  l_ring_proximal_joint: 0.3
  r_index_proximal_joint: 0.3
  r_middle_proximal_joint: 0.3
  r_ring_proximal_joint: 0.3
