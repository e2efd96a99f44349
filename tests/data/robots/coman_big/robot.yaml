# The project COMAN scaled to 1.6 m and 90 kg, hips yaw-roll-pitch (tests/data/robots/make_robots.py).
# No daemon configuration and no bus plan of its own: coman-scenario runs it with the daemon
# defaults and a bus plan generated from this description (docs/new-robot.md).
name: coman_big
urdf: coman_big.urdf
base_link: Waist
imu: {frame: imu_link}
legs:
  left: [LHipYaw, LHipLat, LHipSag, LKneeSag, LAnkLat, LAnkSag]
  right: [RHipYaw, RHipLat, RHipSag, RKneeSag, RAnkLat, RAnkSag]
upper_body: [WaistLat, WaistSag, WaistYaw, LShSag, LShLat, LShYaw, LElbj, RShSag, RShLat, RShYaw, RElbj]
feet:
  left: {link: LFoot, sole_frame: l_sole}
  right: {link: RFoot, sole_frame: r_sole}
sole: {x_min: -0.118, x_max: 0.22, y_min: -0.084, y_max: 0.084}   # COMAN's rectangle x 1.693
nominal_posture:
  LHipSag: -0.30
  LKneeSag: 0.60
  LAnkSag: -0.30
  RHipSag: -0.30
  RKneeSag: 0.60
  RAnkSag: -0.30
  LShLat: 0.15
  RShLat: -0.15
  LElbj: -0.40
  RElbj: -0.40
