# strider with the shortest robot.yaml a new user writes (docs/new-robot.md "Published models"):
# no upper_body key, so every movable joint outside the legs is the upper body (held while
# walking), as for a published humanoid whose arms, hands and head need not be listed one by one.
name: strider
urdf: strider.urdf
base_link: pelvis
imu: {frame: imu}
legs:
  left: [l_hip_roll, l_hip_pitch, l_knee, l_ankle_pitch, l_ankle_roll]
  right: [r_hip_roll, r_hip_pitch, r_knee, r_ankle_pitch, r_ankle_roll]
feet:
  left: {link: l_foot, sole_frame: l_sole}
  right: {link: r_foot, sole_frame: r_sole}
sole: {x_min: -0.08, x_max: 0.14, y_min: -0.055, y_max: 0.055}
nominal_posture: {l_hip_pitch: -0.35, l_knee: 0.70, l_ankle_pitch: -0.35,
                  r_hip_pitch: -0.35, r_knee: 0.70, r_ankle_pitch: -0.35}
