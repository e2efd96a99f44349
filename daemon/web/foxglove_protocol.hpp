#pragma once
// The Foxglove WebSocket protocol (subprotocol "foxglove.websocket.v1", JSON message encoding) as
// comand's viewer speaks it (docs/viewer.md): the server's text messages, the binary frames
// (message data, service call request/response), and the messages built from a telemetry record
// (foxglove.FrameTransforms, foxglove.SceneUpdate, comand.State). Not real-time code: runs on the
// viewer server's thread.

#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

// runtime.hpp first: it brings control/footstep_mpc.hpp before control/side.hpp (the other
// order makes -Wshadow flag Support::kLeft/kRight against side.hpp's constants).
#include "daemon/runtime.hpp"
#include "control/model.hpp"
#include "control/robot_description.hpp"
#include "daemon/telemetry.hpp"

namespace comand::daemon::web {

inline constexpr std::string_view kSubprotocol = "foxglove.websocket.v1";

// Channel ids advertised by the server.
enum class Channel : std::uint32_t {
  kTransforms = 1,  // /tf: foxglove.FrameTransforms (estimated pose, every URDF link in world)
  kScene = 2,       // /scene: foxglove.SceneUpdate (CoM, CoP, support polygon, footsteps, ...)
  kState = 3,       // /comand/state: comand.State (the telemetry record and the status)
  kTruth = 4,       // /truth/tf: foxglove.FrameTransforms of the simulator's ground truth
};
inline constexpr std::uint32_t kRequestService = 1;  // /comand/request (control-socket JSON)

// Binary opcodes.
inline constexpr std::uint8_t kOpMessageData = 0x01;        // server -> client
inline constexpr std::uint8_t kOpServiceCallResponse = 0x03;  // server -> client
inline constexpr std::uint8_t kOpClientServiceCall = 0x02;    // client -> server

[[nodiscard]] nlohmann::json server_info(const std::string& session_id, bool read_only);
[[nodiscard]] nlohmann::json advertise_channels();
[[nodiscard]] nlohmann::json advertise_services();
[[nodiscard]] nlohmann::json status_message(int level, const std::string& message);

// Message data frame: opcode, subscription id (u32 LE), receive time (u64 ns LE), payload.
[[nodiscard]] std::string message_frame(std::uint32_t subscription, std::uint64_t time_ns,
                                        std::string_view payload);

struct ServiceCall {
  std::uint32_t service_id = 0;
  std::uint32_t call_id = 0;
  std::string encoding;
  std::string payload;
};
// Parses a client binary frame of opcode 0x02; nullopt (with `error` set) when malformed.
[[nodiscard]] std::optional<ServiceCall> parse_service_call(std::string_view frame, std::string& error);
[[nodiscard]] std::string service_response_frame(const ServiceCall& call, std::string_view payload);

// Builds the channel messages from one telemetry record. Holds its own kinematics workspace.
class SceneBuilder {
 public:
  explicit SceneBuilder(const control::Robot& robot);

  // World pose of every URDF link at the record's estimated configuration (parent frame "world",
  // child frame the link name) and the world -> base transform.
  [[nodiscard]] nlohmann::json transforms(const TelemetryRecord& r);
  // The same for the simulator's ground truth (child frames prefixed "truth/"); null when the
  // record has none.
  [[nodiscard]] nlohmann::json truth_transforms(const TelemetryRecord& r);
  [[nodiscard]] nlohmann::json scene(const TelemetryRecord& r) const;
  [[nodiscard]] nlohmann::json state(const TelemetryRecord& r, const RuntimeStatus& s) const;

  // Link world poses of the last transforms() call, for tests: {link: [x, y, z]}.
  [[nodiscard]] const control::Data& data() const noexcept { return data_; }

 private:
  [[nodiscard]] nlohmann::json link_transforms(const Eigen::VectorXd& q, double t,
                                               const std::string& prefix);
  const control::Robot& robot_;
  control::Data data_;
  Eigen::VectorXd q_;
};

}  // namespace comand::daemon::web
