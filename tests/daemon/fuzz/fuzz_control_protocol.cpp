// libFuzzer target: one control-socket request line through parse_request()/respond() with a
// handler that accepts everything. Every input must give one JSON object with a boolean "ok",
// serialised by to_line() as exactly one line; nothing may crash or throw out of respond().
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string_view>

#include "daemon/control_protocol.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace comand::daemon;
  const std::string_view line(reinterpret_cast<const char*>(data), size);
  const RequestHandler handler = [](const Request& r) {
    if (r.cmd == "bus") throw RequestError(ErrorCode::wrong_state, "refused");
    return nlohmann::json{{"cmd", r.cmd}, {"args", r.args}};
  };
  const nlohmann::json response = respond(line, PeerCredentials{1, 2, 3}, handler);
  if (!response.is_object() || !response.contains("ok") || !response["ok"].is_boolean()) std::abort();
  const std::string out = to_line(response);
  if (out.empty() || out.back() != '\n' || out.find('\n') != out.size() - 1) std::abort();
  if (!nlohmann::json::accept(out)) std::abort();  // replaced invalid UTF-8: still valid JSON
  return 0;
}
