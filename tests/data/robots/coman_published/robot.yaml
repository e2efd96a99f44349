# The published COMAN URDF (tests/data/reference/coman/coman.urdf, verbatim, meshes absent) with
# no URDF edit: what a new user writes. The missing meshes are left out with a warning; the feet
# get boxes, because a foot's missing mesh is an error (docs/new-robot.md); the forearm/wrist
# joints of that URDF are held with the upper body.
name: coman_published
urdf: ../../reference/coman/coman.urdf
base_link: Waist
collision_boxes:
  LFoot: {size: [0.2, 0.1, 0.04], xyz: [0.03, 0, -0.07]}
  RFoot: {size: [0.2, 0.1, 0.04], xyz: [0.03, 0, -0.07]}
imu: {frame: imu_link}
legs:
  left: [LHipSag, LHipLat, LHipYaw, LKneeSag, LAnkLat, LAnkSag]
  right: [RHipSag, RHipLat, RHipYaw, RKneeSag, RAnkLat, RAnkSag]
upper_body: [WaistLat, WaistSag, WaistYaw, LShSag, LShLat, LShYaw, LElbj, LForearmPlate, LWrj1, LWrj2,
             RShSag, RShLat, RShYaw, RElbj, RForearmPlate, RWrj1, RWrj2]
feet:
  left: {link: LFoot, sole_frame: l_sole}
  right: {link: RFoot, sole_frame: r_sole}
sole: {x_min: -0.07, x_max: 0.13, y_min: -0.05, y_max: 0.05}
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
