#pragma once
// What the live view shows (docs/viewer.md): a ViewerSource gives the viewer server the robot, the
// newest telemetry record and status, the terrain and source-specific state. Two sources:
//   RuntimeSource  a running comand (or coman-scenario --view): Runtime::live_record()/status(),
//                  measured bus loads, the in-process simulator's terrain;
//   ReplaySource   a recorded telemetry log (coman-view): play, pause, seek, speed.
// Every call comes from the viewer server's one thread. Not real-time code.

#include <chrono>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "daemon/runtime.hpp"
#include "control/robot_description.hpp"
#include "daemon/telemetry.hpp"
#include "daemon/web/telemetry_log.hpp"
#include "sim/terrain.hpp"

namespace comand::daemon::web {

class ViewerSource {
 public:
  virtual ~ViewerSource() = default;
  [[nodiscard]] virtual const control::Robot& robot() const = 0;
  [[nodiscard]] virtual std::string run_id() const = 0;
  [[nodiscard]] virtual bool simulated() const = 0;
  // The ground the simulator uses; nullptr: unknown (drawn as a grid at z = 0).
  [[nodiscard]] virtual const sim::Terrain* terrain() const = 0;
  [[nodiscard]] virtual TelemetryRecord record() = 0;
  [[nodiscard]] virtual RuntimeStatus status() = 0;
  // Members added to /comand/state (e.g. "buses", "replay"); an object.
  [[nodiscard]] virtual nlohmann::json extra_state() = 0;
  // Members added to /config.json; an object.
  [[nodiscard]] virtual nlohmann::json extra_config() const = 0;
  // Answers a request the source handles itself (replay_*), nullopt for the others.
  [[nodiscard]] virtual std::optional<nlohmann::json> local_request(const nlohmann::json& request) = 0;
};

// A running runtime. The terrain pointer is taken at construction (immutable after the world is
// built); bus loads are measured from the master's traffic counters over >= 0.5 s of the control
// clock (simulated time with the in-process simulator), without blocking.
class RuntimeSource final : public ViewerSource {
 public:
  explicit RuntimeSource(Runtime& runtime);
  [[nodiscard]] const control::Robot& robot() const override { return runtime_.robot(); }
  [[nodiscard]] std::string run_id() const override { return runtime_.run_id(); }
  [[nodiscard]] bool simulated() const override;
  [[nodiscard]] const sim::Terrain* terrain() const override { return terrain_; }
  [[nodiscard]] TelemetryRecord record() override { return runtime_.live_record(); }
  [[nodiscard]] RuntimeStatus status() override { return runtime_.status(); }
  [[nodiscard]] nlohmann::json extra_state() override;
  [[nodiscard]] nlohmann::json extra_config() const override;
  [[nodiscard]] std::optional<nlohmann::json> local_request(const nlohmann::json&) override { return std::nullopt; }

 private:
  Runtime& runtime_;
  const sim::Terrain* terrain_ = nullptr;
  std::int64_t window_start_ns_ = 0;
  std::vector<hal::BusTraffic> window_start_;
  nlohmann::json buses_ = nlohmann::json::array();
};

// A recorded run. Time runs from the first record's time_s to the last one's; while playing it
// advances with the wall clock times `speed` and stops at the end (or starts over with `loop`).
class ReplaySource final : public ViewerSource {
 public:
  // `robot` must have the log's joints (names checked; throws std::runtime_error naming the first
  // that differs). `terrain` may be null.
  ReplaySource(TelemetryLog log, std::shared_ptr<const control::Robot> robot,
               std::unique_ptr<sim::Terrain> terrain, bool loop);
  [[nodiscard]] const control::Robot& robot() const override { return *robot_; }
  [[nodiscard]] std::string run_id() const override { return log_.run_id; }
  [[nodiscard]] bool simulated() const override;
  [[nodiscard]] const sim::Terrain* terrain() const override { return terrain_.get(); }
  [[nodiscard]] TelemetryRecord record() override;
  [[nodiscard]] RuntimeStatus status() override;
  [[nodiscard]] nlohmann::json extra_state() override;
  [[nodiscard]] nlohmann::json extra_config() const override;
  // replay_play {speed?}, replay_pause, replay_seek {time_s}, status. Other commands: refused
  // (wrong_state: a replay commands no robot).
  [[nodiscard]] std::optional<nlohmann::json> local_request(const nlohmann::json& request) override;

  // The replay clock, for tests: the record shown at log time t (the last one with time_s <= t).
  [[nodiscard]] const TelemetryRecord& at(double t) const;
  [[nodiscard]] double start_s() const noexcept { return log_.records.front().time_s; }
  [[nodiscard]] double end_s() const noexcept { return log_.records.back().time_s; }
  [[nodiscard]] double now_s();
  void play(double speed);
  void pause();
  void seek(double t);

 private:
  using Clock = std::chrono::steady_clock;
  TelemetryLog log_;
  std::shared_ptr<const control::Robot> robot_;
  std::unique_ptr<sim::Terrain> terrain_;
  bool loop_ = false;
  bool playing_ = false;
  double speed_ = 1.0;
  double anchor_t_ = 0.0;        // log time at anchor_wall_
  Clock::time_point anchor_wall_{};
};

// The status a replay shows for a record (what the log holds: state, controller, gait, overruns).
[[nodiscard]] RuntimeStatus replay_status(const TelemetryRecord& r);

// The ground as JSON for the page (/terrain.json, docs/viewer.md): {"kind": "flat"} (or with
// "known": false when there is no terrain), slope {angle_deg, direction_deg, start_m|null},
// rough {nx, ny, resolution_m, x0, y0, floor_m, heights (j * nx + i, m)}, and "friction".
[[nodiscard]] nlohmann::json terrain_json(const sim::Terrain* terrain);

// The ground as a foxglove.SceneUpdate with one entity "terrain" (a triangle list, lifetime 0 =
// until replaced) for Foxglove's 3D panel: flat a 20 m square at z = 0, slope its planes (exact),
// rough the height field decimated to at most `max_samples` per side (every k-th sample, the last
// row and column kept), with the floor. Null when there is no terrain. Sent once per /scene
// subscription.
[[nodiscard]] nlohmann::json terrain_scene(const sim::Terrain* terrain, int max_samples = 101);

}  // namespace comand::daemon::web
