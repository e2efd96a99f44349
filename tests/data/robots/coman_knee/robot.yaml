# COMAN with rolling (split) knees (tests/data/robots/make_robots.py): each knee is two parallel
# joints 3 cm apart with a 0.1 kg mid link; the lower joint (KneeSag2) is a URDF <mimic> of the
# upper (multiplier 1) and has no drive. No daemon configuration and no bus plan of its own:
# coman-scenario runs it with the daemon defaults and a bus plan generated from this description
# (12 leg drives: the mimic joints get none).
name: coman_knee
urdf: coman_knee.urdf
base_link: Waist
imu: {frame: imu_link}
legs:
  left: [LHipSag, LHipLat, LHipYaw, LKneeSag, LKneeSag2, LAnkLat, LAnkSag]
  right: [RHipSag, RHipLat, RHipYaw, RKneeSag, RKneeSag2, RAnkLat, RAnkSag]
upper_body: [WaistLat, WaistSag, WaistYaw, LShSag, LShLat, LShYaw, LElbj, RShSag, RShLat, RShYaw, RElbj]
feet:
  left: {link: LFoot, sole_frame: l_sole}
  right: {link: RFoot, sole_frame: r_sole}
sole: {x_min: -0.07, x_max: 0.13, y_min: -0.05, y_max: 0.05}
nominal_posture:   # the knee bends 0.60 rad in all: 0.30 on each of its two joints
  LHipSag: -0.30
  LKneeSag: 0.30
  LAnkSag: -0.30
  RHipSag: -0.30
  RKneeSag: 0.30
  RAnkSag: -0.30
  LShLat: 0.15
  RShLat: -0.15
  LElbj: -0.40
  RElbj: -0.40
