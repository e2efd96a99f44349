# The project COMAN in the form published URDFs take (tests/data/robots/make_robots.py): root link
# base_link, pelvis frame pointing backward, STL collision meshes, transmissions, zero hip-motor
# inertias, leg damping 1.0 N m s/rad, sole frames as offsets from the feet. Nothing below is
# specific to that: it is the short robot.yaml of docs/new-robot.md.
name: coman_zoo
urdf: coman_zoo.urdf
base_link: Waist
meshes: {paths: [.]}             # package://coman_zoo/meshes/x.stl -> ./meshes/x.stl
imu: {frame: imu_link}
legs:
  left: [LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag]
  right: [RHipSag, RHipLat, RHipYaw, RKneeSag, RAnkLat, RAnkSag]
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
