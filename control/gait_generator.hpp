#pragma once
// Layer 2: trajectory pattern generator (paper section III) around the layer-3 footstep MPC.
//
// A fixed-timing phase machine: standing (double support) → a short initial double support that
// shifts the CoM towards the first stance foot, to rest where the lateral LIPM limit cycle has
// zero lateral speed (a distance d / cosh(Δt / 2τ) from the stance foot) → a first single-support
// phase of Δt / 2 (the second half of a limit-cycle phase) → alternating phases of duration Δt
// → on stop, phases with a zero command until the feet are side by side, then a double support
// that brings the CoM back
// over the middle of the feet → standing. Every cycle it
//  - asks the footstep MPC (Eq. 9-16) for the next footstep, from the current CoM state and the
//    time left in the phase (single support only);
//  - sets the CoM acceleration from the LIPM, Eq. 3, in x-y, and a PD to the height z0 in z;
//  - rotates the base by ω·Δt per phase (slerp of the yaw, min-jerk timing) and holds it level;
//  - moves the swing foot along a C2 reference to the moving footstep target with the Eq. 8 arc
//    (normalised apex z_cl), rotates it to the planned heading by slerp;
//  - turns references into task accelerations by PD tracking, for layer 1.
// Inputs are task-space quantities from the state estimator; "foot" means the contact frame at
// the centre of the sole rectangle, on the sole plane. All world frame. update() is real-time safe.

#include <array>
#include <cstdint>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "control/footstep_mpc.hpp"
#include "control/side.hpp"
#include "control/trajectory.hpp"

namespace comand::control {

enum class GaitPhase : std::uint8_t {
  kStanding,       // double support, CoM held over the middle of the feet
  kStartShift,     // initial double support: CoM shifts towards the first stance foot
  kSingleSupport,  // one foot swings (support tells which stands)
  kStopShift,      // final double support: CoM returns to the middle, then standing
};

[[nodiscard]] const char* to_string(GaitPhase phase) noexcept;

[[nodiscard]] constexpr int side_index(Support s) noexcept {
  return s == Support::kLeft ? kLeft : kRight;
}

// Upper bound of GaitParams::step_timing_candidates (fixed-size scratch, real-time safe).
inline constexpr int kMaxStepTimingCandidates = 20;

struct GaitParams {
  FootstepMpcParams mpc{};          // z0, Δt, d, horizon, weights
  double start_shift_s = 0.4;       // duration of the initial double support
  double stop_shift_s = 0.6;        // duration of the final double support
  int stop_phases = 2;              // at least this many zero-command phases before stopping, then
                                    // until the feet are side by side (at most 6 more)
  double swing_clearance_m = 0.04;  // z_cl, apex of the swing arc (Eq. 8)
  double swing_freeze_s = 0.06;     // the footstep target is frozen this long before touchdown
  // Blind landing on non-level ground: the swing foot lands on the plane of the stance sole
  // (height at the footstep and orientation), its tilt limited to this; 0: always level ground.
  double max_terrain_tilt_rad = 0.35;
  // Heading hold: the commanded yaw rate is integrated into a heading reference, and each phase's
  // yaw rate is corrected by heading_gain × (reference − stance heading), at most
  // max_heading_correction_radps (feet that slip in yaw, on slopes or low friction, no longer
  // turn the walk). 0: off.
  double heading_gain = 1.0;                 // 1/s
  double max_heading_correction_radps = 0.3;
  // Speed hold: at each touchdown the mean CoM velocity of the last stride (two steps, so the
  // lateral sway cancels; heading frame) is compared with the mean command over it, and
  // speed_correction_gain × that error (each axis at most max_speed_error_mps) is added to a
  // correction of the velocity the footstep MPC is asked for, at most max_speed_correction_mps
  // per axis. It removes the steady error of the LIPM against the real robot (COMAN walked 7 %
  // slow without it). Strides whose command changed by more than 0.02 m/s are not used; the
  // correction is cleared when the robot stops. 0: off.
  double speed_correction_gain = 0.3;       // per stride
  double max_speed_error_mps = 0.05;
  double max_speed_correction_mps = 0.1;
  // Touchdown detection (GaitInput::touchdown, from the controller's contact estimator): a swing
  // foot that has been unloaded and touches down after touchdown_min_progress of its phase ends
  // the phase there (early touchdown); one that has not touched down when the phase ends keeps
  // descending at touchdown_speed_mps for at most late_touchdown_max_s (late touchdown). The
  // swing arc then meets the expected ground at touchdown_speed_mps (not at rest), so that a
  // foot lands with a detectable force at the planned time. false, or a foot never seen
  // unloaded: fixed timing, landing at rest.
  bool touchdown_detection = false;  // off by default: docs/walking.md (not yet a gain)
  double touchdown_min_progress = 0.6;
  double late_touchdown_max_s = 0.0;  // 0: off (see docs/walking.md: it costs speed accuracy)
  double touchdown_speed_mps = 0.0;
  // Step timing adaptation: every single-support cycle the time left in the phase is chosen among
  // candidates (the current value ± k step_timing_resolution_s, k ≤ step_timing_candidates) by
  // the footstep MPC's objective plus step_timing_weight × (change)², the phase kept within
  // [min_step_fraction, max_step_fraction] × Δt; not after the swing target is frozen. false: the
  // paper's fixed Δt.
  bool step_timing_adaptation = true;
  double min_step_fraction = 0.6;
  double max_step_fraction = 1.0;  // shorten only: lengthening made walking under delay 6 % faster
  double step_timing_resolution_s = 0.02;
  int step_timing_candidates = 5;
  double step_timing_weight = 1.0;  // objective units per s²
  // PD gains (stiffness 1/s², damping 1/s).
  Eigen::Vector3d com_kp{100.0, 100.0, 100.0};  // x-y used while standing / shifting only
  Eigen::Vector3d com_kd{20.0, 20.0, 20.0};
  Eigen::Vector3d base_kp{200.0, 200.0, 200.0};
  Eigen::Vector3d base_kd{30.0, 30.0, 30.0};
  Eigen::Vector3d swing_kp{900.0, 900.0, 900.0};
  Eigen::Vector3d swing_kd{60.0, 60.0, 60.0};
  Eigen::Vector3d swing_rot_kp{400.0, 400.0, 400.0};
  Eigen::Vector3d swing_rot_kd{40.0, 40.0, 40.0};
};

// Validates every field; throws std::invalid_argument naming the parameter and value.
void validate(const GaitParams& params);

struct FootMeasurement {
  Eigen::Vector3d p = Eigen::Vector3d::Zero();
  Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d v = Eigen::Vector3d::Zero();
  Eigen::Vector3d w = Eigen::Vector3d::Zero();
};

struct VelocityCommand {
  double vx_mps = 0.0;    // forward, robot frame
  double vy_mps = 0.0;    // lateral (left), robot frame
  double wz_radps = 0.0;  // yaw rate
};

struct GaitInput {
  Eigen::Vector3d com_p = Eigen::Vector3d::Zero();
  Eigen::Vector3d com_v = Eigen::Vector3d::Zero();
  Eigen::Quaterniond base_q = Eigen::Quaterniond::Identity();
  Eigen::Vector3d base_w = Eigen::Vector3d::Zero();
  std::array<FootMeasurement, 2> foot{};  // kLeft, kRight
  VelocityCommand command{};
  bool walk = false;  // walking requested (false: come to a stop, stand)
  // Contact estimate per foot (kLeft, kRight), e.g. from the joint torques and the model; only
  // read with touchdown_detection. valid = false: no estimate (fixed timing).
  std::array<bool, 2> touchdown{false, false};
  // Some load on the foot (above the lift-off level): ends a late touchdown's extension.
  std::array<bool, 2> loaded{false, false};
  bool touchdown_valid = false;
};

// Counters of the touchdown and timing logic since reset (telemetry, tests).
struct GaitEvents {
  int early_touchdowns = 0;   // phases ended by a detected touchdown before their planned end
  int late_touchdowns = 0;    // phases extended because the foot had not touched down
  int forced_touchdowns = 0;  // extensions that ran out without a detected touchdown
  int retimed_phases = 0;     // phases whose duration the step timing adaptation changed
};

struct GaitOutput {
  // Task accelerations for layer 1 (world frame).
  Eigen::Vector3d com_acc = Eigen::Vector3d::Zero();
  Eigen::Vector3d base_angular_acc = Eigen::Vector3d::Zero();
  std::array<Eigen::Matrix<double, 6, 1>, 2> foot_acc{};  // [linear; angular]; zero when in contact
  std::array<bool, 2> contact{true, true};
  std::array<double, 2> support_weight{0.5, 0.5};  // double-support force distribution
  // State of the phase machine and references, for telemetry and tests.
  GaitPhase phase = GaitPhase::kStanding;
  Support support = Support::kRight;  // stance foot in single support
  double phase_time_s = 0.0;
  double phase_duration_s = 0.0;
  int steps = 0;  // completed single-support phases
  Eigen::Vector3d com_ref = Eigen::Vector3d::Zero();
  Sample3 swing_ref{};
  OrientationSample base_ref{};
  FootstepPlan plan{};  // valid in single support
  FootstepMpcStatus mpc_status = FootstepMpcStatus::kOk;
  double mpc_time_us = 0.0;            // compute time of this cycle's MPC solve
  double late_touchdown_s = 0.0;       // time the current phase has run past its end (extension)
  GaitEvents events{};
  Eigen::Vector2d speed_correction = Eigen::Vector2d::Zero();  // speed hold, heading frame, m/s
};

class GaitGenerator {
 public:
  // Throws std::invalid_argument on invalid parameters.
  explicit GaitGenerator(const GaitParams& params);

  // Back to standing, references taken from the measurement (call before the first update and
  // after re-arming).
  void reset(const GaitInput& input) noexcept;
  // One control cycle of duration dt_s. Real-time safe.
  void update(const GaitInput& input, double dt_s, GaitOutput& out) noexcept;

  [[nodiscard]] GaitPhase phase() const noexcept { return phase_; }
  [[nodiscard]] const GaitParams& params() const noexcept { return params_; }
  // Takes new parameters (validated; throws like the constructor). Not real-time safe: the MPC is
  // re-factored. Call between cycles from the thread that owns the generator.
  void set_params(const GaitParams& params);
  // Same for parameters whose `mpc` part equals the current one (the caller checked and validated):
  // real-time safe (no allocation), the MPC is kept.
  void set_params_keep_mpc(const GaitParams& params);

 private:
  void enter_standing(const GaitInput& in) noexcept;
  void enter_start_shift(const GaitInput& in) noexcept;
  void enter_single_support(const GaitInput& in, Support support, double duration_s) noexcept;
  void enter_stop_shift(const GaitInput& in) noexcept;
  void double_support_outputs(const GaitInput& in, GaitOutput& out) noexcept;
  void single_support_outputs(const GaitInput& in, double dt_s, GaitOutput& out) noexcept;
  // Step timing adaptation: may change phase_duration_s_ (and the swing's remaining time).
  void adapt_step_timing(const FootstepMpcInput& mi) noexcept;
  // Speed at which the swing foot meets the expected ground (0 without touchdown detection).
  [[nodiscard]] double landing_speed(const GaitInput& in) const noexcept {
    return params_.touchdown_detection && in.touchdown_valid ? params_.touchdown_speed_mps : 0.0;
  }
  [[nodiscard]] bool settled(const GaitInput& in) const noexcept;
  [[nodiscard]] Eigen::Vector3d feet_midpoint(const GaitInput& in) const noexcept;

  GaitParams params_;
  FootstepMpc mpc_;
  GaitPhase phase_ = GaitPhase::kStanding;
  Support support_ = Support::kRight;
  double phase_time_s_ = 0.0;
  double phase_duration_s_ = 0.0;
  int steps_ = 0;
  int stop_countdown_ = -1;  // zero-command phases done since a stop request; -1 walking
  // Double-support CoM motion: quintic from (p0, v0) to target at rest.
  Eigen::Vector3d shift_p0_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d shift_v0_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d shift_target_ = Eigen::Vector3d::Zero();
  // Base yaw reference over the phase.
  Eigen::Quaterniond base_q0_ = Eigen::Quaterniond::Identity();
  Eigen::Quaterniond base_q1_ = Eigen::Quaterniond::Identity();
  // Swing foot.
  SwingReference swing_;
  double swing_ground_z_ = 0.0;  // assumed landing height (blind: the stance foot's)
  // Blind terrain guess: the plane of the stance sole (point, unit normal, world), clamped to
  // max_terrain_tilt_rad. The swing foot lands on it, parallel to it.
  Eigen::Vector3d ground_point_ = Eigen::Vector3d::Zero();
  Eigen::Vector3d ground_normal_ = Eigen::Vector3d::UnitZ();
  Eigen::Quaterniond ground_tilt_ = Eigen::Quaterniond::Identity();  // e_z → ground_normal_
  Eigen::Quaterniond swing_q0_ = Eigen::Quaterniond::Identity();
  double stance_heading_rad_ = 0.0;   // θ[0] of the current phase
  double heading_ref_rad_ = 0.0;      // integrated yaw-rate command (heading hold)
  double heading_correction_radps_ = 0.0;  // added to the commanded yaw rate this phase
  // Speed hold: the last three touchdowns (time, CoM xy, command in the heading frame), newest
  // last; the correction added to the commanded velocity (heading frame).
  struct StepSample {
    double t_s = 0.0;
    Eigen::Vector2d com = Eigen::Vector2d::Zero();
    Eigen::Vector2d command = Eigen::Vector2d::Zero();
    double heading_rad = 0.0;
  };
  std::array<StepSample, 3> step_samples_{};
  int step_sample_count_ = 0;
  Eigen::Vector2d speed_correction_ = Eigen::Vector2d::Zero();
  double walk_time_s_ = 0.0;  // since reset()
  void update_speed_correction(const GaitInput& in) noexcept;
  double com_height_ground_z_ = 0.0;  // ground height the CoM height z0 refers to
  FootstepPlan plan_{};
  // Touchdown and timing state of the current single-support phase.
  double swing_progress_ = 0.0;   // s ∈ [0, 1] of the swing arc (reaches 1 at the phase end)
  bool swing_unloaded_ = false;   // the swing foot was seen out of contact in this phase
  bool retimed_ = false;          // this phase's duration was changed
  double landing_z_ = 0.0;        // swing target height at the planned end
  Eigen::Vector2d landing_xy_ = Eigen::Vector2d::Zero();
  GaitEvents events_{};
};

}  // namespace comand::control
