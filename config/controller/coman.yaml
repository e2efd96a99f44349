# comand controller parameters (docs/parameters.md). Every key is checked on load:
# an unknown name, a wrong type or a value out of bounds is an error naming the key.
estimator:
  use_kalman: true  # true or false; fuse accelerometer and leg odometry in a Kalman filter (false: leg odometry only)
  orientation_time_constant_s: 0.1  # a number in [0, 10] s; complementary filter time constant (gyro integration pulled towards the IMU orientation); 0 = IMU as is
  joint_velocity_cutoff_hz: 0  # a number in [0, 1000] Hz; first-order low-pass cutoff on joint velocities; 0 = off
  kf_accel_noise_m_s2: 1  # a number in [1e-06, 100] m/s^2; Kalman process noise: std of the predicted acceleration
  kf_position_noise_m: 0.03  # a number in [1e-06, 10] m; Kalman measurement noise: std of the odometry base position
  kf_velocity_noise_m_s: 0.05  # a number in [1e-06, 10] m/s; Kalman measurement noise: std of the odometry base velocity
  kf_initial_position_std_m: 0.01  # a number in [1e-09, 10] m; Kalman initial position std at reset
  kf_initial_velocity_std_m_s: 0.1  # a number in [1e-09, 10] m/s; Kalman initial velocity std at reset
  max_imu_quaternion_norm_error: 0.1  # a number in [0, 0.9]; IMU quaternions whose norm is further than this from 1 are refused
  joint_position_time_constant_s: 0.02  # a number in [0, 1] s; complementary filter on joint positions (joint rates integrated, pulled towards the encoders); 0 = encoders as is
  kf_innovation_gate: 0  # a number in [0, 100]; Kalman odometry gate in standard deviations: a larger velocity innovation has its noise scaled by distance / gate; 0 = off
gait:
  start_shift_s: 0.4  # a number in [0.05, 5] s; duration of the initial double support that shifts the CoM before the first step
  stop_shift_s: 0.6  # a number in [0.05, 5] s; duration of the final double support that brings the CoM between the feet
  stop_phases: 2  # an integer in [1, 10]; at least this many zero-command steps before stopping (then until the feet are side by side)
  swing_clearance_m: 0.04  # a number in [0, 0.3] m; apex height z_cl of the swing arc (Eq. 8)
  swing_freeze_s: 0.06  # a number in [0, 5] s; the footstep target is frozen this long before touchdown (< step_duration_s)
  max_terrain_tilt_rad: 0.35  # a number in [0, 0.8] rad; limit on the ground tilt guessed from the stance sole (the swing foot lands on that plane)
  heading_gain: 1  # a number in [0, 10] 1/s; heading hold: each step corrects the heading towards the integrated yaw-rate command
  max_heading_correction_radps: 0.3  # a number in [0, 2] rad/s; heading hold: largest yaw-rate correction
  touchdown_detection: false  # true or false; end a swing at the detected touchdown (early) or keep descending until it (late); false: fixed timing
  touchdown_min_progress: 0.6  # a number in [0, 1]; a touchdown ends the phase only after this fraction of it
  late_touchdown_max_s: 0  # a number in [0, 1] s; longest extension of a phase whose swing foot has not touched down
  touchdown_speed_mps: 0  # a number in [0, 2] m/s; with touchdown detection: speed at which the swing foot meets the expected ground and keeps descending after a late phase end
  step_timing_adaptation: true  # true or false; choose the time left in each step by the footstep MPC's objective (false: fixed step duration)
  min_step_fraction: 0.6  # a number in [0.25, 1]; shortest step the timing adaptation may make, as a fraction of gait.mpc.step_duration_s
  max_step_fraction: 1  # a number in [1, 2]; longest step the timing adaptation may make, as a fraction of gait.mpc.step_duration_s
  step_timing_resolution_s: 0.02  # a number in [0.001, 0.2] s; spacing of the candidate step times
  step_timing_candidates: 5  # an integer in [0, 20]; candidate step times on each side of the current one, per control cycle
  step_timing_weight: 1  # a number in [0, 1e+06] 1/s^2; penalty on changing the step time, in MPC objective units per s^2
  com_kp:
    x: 100  # a number in [0, 10000] 1/s^2; CoM PD stiffness (x-y while standing/shifting only) (x)
    y: 100  # a number in [0, 10000] 1/s^2; CoM PD stiffness (x-y while standing/shifting only) (y)
    z: 100  # a number in [0, 10000] 1/s^2; CoM PD stiffness (x-y while standing/shifting only) (z)
  com_kd:
    x: 20  # a number in [0, 1000] 1/s; CoM PD damping (x)
    y: 20  # a number in [0, 1000] 1/s; CoM PD damping (y)
    z: 20  # a number in [0, 1000] 1/s; CoM PD damping (z)
  base_kp:
    x: 200  # a number in [0, 10000] 1/s^2; base orientation PD stiffness (x)
    y: 200  # a number in [0, 10000] 1/s^2; base orientation PD stiffness (y)
    z: 200  # a number in [0, 10000] 1/s^2; base orientation PD stiffness (z)
  base_kd:
    x: 30  # a number in [0, 1000] 1/s; base orientation PD damping (x)
    y: 30  # a number in [0, 1000] 1/s; base orientation PD damping (y)
    z: 30  # a number in [0, 1000] 1/s; base orientation PD damping (z)
  swing_kp:
    x: 900  # a number in [0, 1e+05] 1/s^2; swing foot position PD stiffness (x)
    y: 900  # a number in [0, 1e+05] 1/s^2; swing foot position PD stiffness (y)
    z: 900  # a number in [0, 1e+05] 1/s^2; swing foot position PD stiffness (z)
  swing_kd:
    x: 60  # a number in [0, 1000] 1/s; swing foot position PD damping (x)
    y: 60  # a number in [0, 1000] 1/s; swing foot position PD damping (y)
    z: 60  # a number in [0, 1000] 1/s; swing foot position PD damping (z)
  swing_rot_kp:
    x: 400  # a number in [0, 1e+05] 1/s^2; swing foot orientation PD stiffness (x)
    y: 400  # a number in [0, 1e+05] 1/s^2; swing foot orientation PD stiffness (y)
    z: 400  # a number in [0, 1e+05] 1/s^2; swing foot orientation PD stiffness (z)
  swing_rot_kd:
    x: 40  # a number in [0, 1000] 1/s; swing foot orientation PD damping (x)
    y: 40  # a number in [0, 1000] 1/s; swing foot orientation PD damping (y)
    z: 40  # a number in [0, 1000] 1/s; swing foot orientation PD damping (z)
  mpc:
    com_height_m: 0.48  # a number in [0.1, 3] m; LIPM height z0 (ignored when controller.com_height_from_model is true)
    gravity_mps2: 9.81  # a number in [1, 30] m/s^2; gravity of the LIPM
    step_duration_s: 0.4  # a number in [0.1, 1.5] s; duration of one single-support phase (Delta t)
    half_step_width_m: 0.08  # a number in [0, 0.5] m; d: nominal lateral distance of a footstep from the walking line
    horizon: 5  # an integer in [1, 10]; number N of planned footsteps
    weight_com_midpoint:
      x: 1  # a number in [0, 1e+06] 1/m^2; Q_q: CoM at mid-phase vs the reference midpoints (Eq. 16) (x)
      y: 1  # a number in [0, 1e+06] 1/m^2; Q_q: CoM at mid-phase vs the reference midpoints (Eq. 16) (y)
    weight_com_velocity:
      x: 10  # a number in [0, 1e+06] s^2/m^2; Q_dq: CoM velocity at the phase ends vs the command (Eq. 16) (x)
      y: 10  # a number in [0, 1e+06] s^2/m^2; Q_dq: CoM velocity at the phase ends vs the command (Eq. 16) (y)
    weight_footstep:
      x: 1  # a number in [0, 1e+06] 1/m^2; Q_p: footsteps vs the reference footsteps (Eq. 16) (x)
      y: 1  # a number in [0, 1e+06] 1/m^2; Q_p: footsteps vs the reference footsteps (Eq. 16) (y)
    weight_footstep_delta:
      x: 10  # a number in [0, 1e+06] 1/m^2; Q_dp: step-to-step change vs the reference (Eq. 16) (x)
      y: 10  # a number in [0, 1e+06] 1/m^2; Q_dp: step-to-step change vs the reference (Eq. 16) (y)
    friction_constraint: false  # true or false; constrain |p_com - p_base| <= mu z0 at the phase ends (inner octagon, QP)
    friction_mu: 0.6  # a number in [0.01, 2]; mu of the footstep friction constraint (a design margin, not the ground's friction)
    friction_at_touchdown: true  # true or false; friction constraint also at the start of each planned phase
    crossing_constraint: false  # true or false; keep consecutive footsteps at least min_step_width_m apart laterally (no leg crossing)
    min_step_width_m: 0.11  # a number in [0, 0.5] m; smallest lateral distance between consecutive footsteps (crossing constraint)
    reach_constraint: false  # true or false; keep every step inside the kinematic box below
    max_step_length_m: 0.22  # a number in [0.01, 1] m; largest forward/backward step in the heading frame (reach constraint)
    max_step_width_m: 0.27  # a number in [0.01, 1] m; largest outward lateral distance between consecutive footsteps (reach constraint)
wbc:
  friction_mu: 0.6  # a number in [0.01, 2]; linearised friction pyramid coefficient (keep below the true ground friction)
  yaw_friction_mu: 0.02  # a number in [0, 0.5] m; mu_rot: |m_z| <= mu_rot f_z
  min_normal_force_n: 5  # a number in [0, 200] N; f_z lower bound on every contact foot
  cop_margin_m: 0.005  # a number in [0, 0.04] m; CoP kept this far inside the sole rectangle
  torque_limit_scale: 1  # a number in [0.05, 1]; fraction of the URDF effort limits used
  stance_damping: 70  # a number in [0, 1000] 1/s; k_d of the stance-foot no-slip acceleration constraint
  w_qdd: 1e-04  # a number in [1e-09, 1000]; cost weight of joint and base-linear accelerations
  w_base_angular: 10  # a number in [0, 10000]; cost weight of base angular acceleration tracking
  w_torque: 0.001  # a number in [0, 100]; cost weight of leg torques
  w_force: 1e-05  # a number in [1e-09, 100]; cost weight of contact forces (scaled per foot by its support weight)
  w_moment: 0.001  # a number in [1e-09, 1000]; cost weight of contact moments (weak ankles)
  w_sigma: 1000  # a number in [0.001, 1e+08]; cost weight of the CoM dynamics slack sigma
  qp_max_iterations: 50  # an integer in [1, 1e+05]; cap on active-set changes per whole-body QP solve (a capped solve is a failed cycle)
  w_stance_slack: 1e+05  # a number in [0, 1e+08]; cost weight of the stance-foot no-slip slack that keeps the QP feasible (0: hard constraint)
  w_swing: 10  # a number in [0, 1e+06]; cost weight of swing-foot linear acceleration tracking
  w_swing_rotation: 10  # a number in [0, 1e+06]; cost weight of swing-foot angular acceleration tracking
  upper_acc_kp: 100  # a number in [0, 10000] 1/s^2; upper-body posture: acceleration PD stiffness, realised through the full model
  upper_acc_kd: 20  # a number in [0, 1000] 1/s; upper-body posture: acceleration PD damping
  upper_kp: 0  # a number in [0, 5000] N m/rad; optional joint-level upper-body PD stiffness on top (oscillates light arm joints under delay)
  upper_kd: 0  # a number in [0, 500] N m s/rad; optional joint-level upper-body PD damping
  joint_damping_fraction: 0  # a number in [0, 1.5]; fraction of the URDF joint damping the torques compensate (0: none)
  joint_friction_fraction: 0  # a number in [0, 1.5]; fraction of the URDF joint Coulomb friction the torques compensate (0: none)
  friction_velocity_rad_s: 0.05  # a number in [1e-04, 10] rad/s; joint speed of the smooth friction sign tanh(qd / this)
controller:
  com_height_from_model: true  # true or false; use the CoM height of the nominal posture (robot.yaml) as z0 instead of gait.mpc.com_height_m
  com_height_offset_m: -0.065  # a number in [-0.2, 0.05] m; added to the model's CoM height (negative: more bent knees, longer reach)
  delay_compensation_s: 0  # a number in [0, 0.063] s; known loop delay (sensor age + actuation): the state is predicted over it
  contact_point_odometry: true  # true or false; leg odometry anchored at each stance foot's estimated centre of pressure (false: sole origin)
  load_weighted_odometry: false  # true or false; leg odometry from the loaded feet, weighted by their estimated normal forces (false: contact schedule)
contact:
  observer_gain: 60  # a number in [0.001, 1000] 1/s; bandwidth of the momentum observer's external-force estimate
  touchdown_force_n: 60  # a number in [0.001, 10000] N; estimated normal force above which a foot is in contact
  liftoff_fraction: 0.4  # a number in [0, 1]; a foot is out of contact below this fraction of touchdown_force_n
  touchdown_cycles: 3  # an integer in [1, 100]; consecutive cycles above touchdown_force_n for a touchdown
