# coman_zoo with its ankle roll joints fixed (tests/data/robots/make_robots.py): 5-joint legs
# without ankle roll, as Unitree H1's; `coman-model check` warns of both legs ('legs'). No daemon
# configuration of its own: coman-scenario runs it with the daemon defaults and a generated bus
# plan (docs/new-robot.md "Legs without ankle roll").
name: coman_noroll
urdf: coman_noroll.urdf
base_link: Waist
meshes: {paths: [../coman_zoo]}  # package://coman_zoo/meshes/x.stl -> ../coman_zoo/meshes/x.stl
imu: {frame: imu_link}
legs:
  left: [LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkSag]
  right: [RHipSag, RHipLat, RHipYaw, RKneeSag, RAnkSag]
upper_body: [WaistLat, WaistSag, WaistYaw, LShSag, LShLat, LShYaw, LElbj, RShSag, RShLat, RShYaw, RElbj]
feet:
  left: {link: LFoot, sole_frame: l_sole, sole_offset: {xyz: [0, 0, -0.09]}}
  right: {link: RFoot, sole_frame: r_sole, sole_offset: {xyz: [0, 0, -0.09]}}
sole:
  left: {x_min: -0.07, x_max: 0.13, y_min: -0.05, y_max: 0.05}
  right: {x_min: -0.07, x_max: 0.13, y_min: -0.05, y_max: 0.05}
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
