// coman-can: look at a CANopen bus and at device descriptions.
//   coman-can eds info FILE                 identity, device type/profile, PDOs, CiA 402 objects of an EDS/DCF
//   coman-can dump FILE                     decode a candump -L log (comand --can-log, candump -L) as CANopen
//   coman-can scan -i can0 [--timeout-ms N] nodes 1..127: NMT state (heartbeat), 0x1000, 0x1018
//   coman-can sdo read  -i can0 -n NODE INDEX[:SUB]
//   coman-can sdo write -i can0 -n NODE INDEX[:SUB] VALUE [--size 1|2|4]
//   coman-can nmt -i can0 start|stop|preop|reset|reset-comm [-n NODE]  (node 0 = all)
// Exit 0 on success, 1 on an error (message on stderr), 2 on a malformed command line.
#include <CLI/CLI.hpp>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <map>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "hal/canopen.hpp"
#include "hal/cia402.hpp"
#include "hal/eds.hpp"
#include "hal/eds_check.hpp"
#include "hal/protocol.hpp"
#include "hal/socketcan.hpp"
#include "daemon/tools/tool_cli.hpp"

namespace {

namespace co = comand::hal::canopen;
namespace eds = comand::hal::eds;
using comand::hal::CanFrame;

std::string hex(std::uint64_t v, int width = 8) {
  char b[32];
  std::snprintf(b, sizeof(b), "0x%0*llX", width, static_cast<unsigned long long>(v));
  return b;
}

const char* profile_name(unsigned p) {
  switch (p) {
    case 0: return "no standard profile";
    case 401: return "CiA 401 generic I/O";
    case 402: return "CiA 402 drives and motion control";
    case 404: return "CiA 404 measuring devices";
    case 406: return "CiA 406 encoders";
    case 410: return "CiA 410 inclinometers";
    default: return "other profile";
  }
}

// ---- eds info
int eds_info(const std::string& file) {
  const eds::DeviceDescription d = eds::load(file);
  std::cout << file << ": " << (d.dcf ? "DCF" : "EDS") << (d.eds_version.empty() ? "" : " (EDSVersion " + d.eds_version + ")") << "\n";
  if (!d.file_description.empty()) std::cout << "  description: " << d.file_description << "\n";
  std::cout << "  vendor:   " << (d.device.vendor_name.empty() ? "?" : d.device.vendor_name) << ", vendor-ID "
            << (d.vendor_id() ? hex(*d.vendor_id()) : "?") << "\n";
  std::cout << "  product:  " << (d.device.product_name.empty() ? "?" : d.device.product_name) << ", product code "
            << (d.product_code() ? hex(*d.product_code()) : "?") << ", revision " << (d.revision() ? hex(*d.revision()) : "?");
  if (!d.device.order_code.empty()) std::cout << ", order code " << d.device.order_code;
  std::cout << "\n";
  const std::string name = d.string_value(0x1008, 0);
  if (!name.empty()) std::cout << "  device name (0x1008): " << name << "\n";
  if (const auto t = d.value(0x1000, 0)) {
    const unsigned p = static_cast<unsigned>(*t & 0xFFFF);
    std::cout << "  device type (0x1000): " << hex(*t) << " = profile " << p << " (" << profile_name(p) << "), additional info "
              << hex(*t >> 16, 4) << "\n";
  } else {
    std::cout << "  device type (0x1000): missing\n";
  }
  std::cout << "  baud rates (kbit/s):";
  for (int b : d.device.baud_rates_kbit) std::cout << " " << b;
  std::cout << (d.device.baud_rates_kbit.empty() ? " none listed" : "") << "\n";
  std::cout << "  PDOs: " << d.rpdo_count() << " RPDO, " << d.tpdo_count() << " TPDO; LSS " << (d.device.lss_supported ? "yes" : "no")
            << "; " << d.objects.size() << " objects\n";
  if (d.dcf) {
    std::cout << "  commissioning: node " << d.commissioning.node_id;
    if (!d.commissioning.node_name.empty()) std::cout << " (" << d.commissioning.node_name << ")";
    if (d.commissioning.baudrate_kbit != 0) std::cout << ", " << d.commissioning.baudrate_kbit << " kbit/s";
    std::cout << "\n";
  }
  int found = 0;
  for (const auto& [index, o] : d.objects) {
    if (index < 0x6000 || index > 0x67FF) continue;
    if (found++ == 0) std::cout << "  CiA 402 objects:\n";
    for (const auto& [sub, e] : o.subs) {
      if (o.subs.size() > 1 && sub == 0) continue;
      char line[200];
      std::snprintf(line, sizeof(line), "    0x%04X:%02X %-40s %-15s %-5s%s", index, sub, e.name.c_str(),
                    eds::data_type_name(e.data_type), eds::to_string(e.access), e.pdo_mapping ? " PDO" : "");
      std::cout << line << "\n";
    }
  }
  if (found == 0) std::cout << "  CiA 402 objects: none\n";
  if (const auto modes = d.value(0x6502, 0)) {
    static const char* names[] = {"pp", "vl", "pv", "tq", "?", "hm", "ip", "csp", "csv", "cst", "cstca"};
    std::cout << "  supported drive modes (0x6502 = " << hex(*modes) << "):";
    for (int b = 0; b <= 10; ++b) {
      if ((*modes >> b) & 1U) std::cout << " " << names[b];
    }
    std::cout << "\n";
  }
  if (d.value(0x1000, 0) && (*d.value(0x1000, 0) & 0xFFFF) == 402) {
    for (const bool fd : {false, true}) {
      const auto problems = comand::hal::check_node_description(d, comand::hal::protocol::drive_pdos(fd), comand::hal::NodeRole::kDrive, true, false);
      std::cout << "  as a comand drive at full rate on " << (fd ? "CAN FD" : "classic CAN") << ": "
                << (problems.empty() ? "fits" : "does not fit") << "\n";
      for (const std::string& p : problems) std::cout << "    - " << p << "\n";
    }
  }
  return 0;
}

// ---- dump: decode one CAN frame as CANopen
std::string decode(const CanFrame& f) {
  std::ostringstream o;
  const std::uint32_t fn = f.id & 0x780;
  const unsigned node = f.id & 0x7F;
  if (f.is_extended()) return "extended frame (not CANopen)";
  if (f.id == 0x000) {
    co::NmtCommand c{};
    std::uint8_t n = 0;
    if (co::parse_nmt(f, c, n) != co::Parse::kOk) return "NMT (malformed)";
    const char* what = c == co::NmtCommand::kStart ? "start" : c == co::NmtCommand::kStop ? "stop"
                     : c == co::NmtCommand::kEnterPreOperational ? "enter pre-operational"
                     : c == co::NmtCommand::kResetNode ? "reset node" : "reset communication";
    o << "NMT " << what << " node " << (n == 0 ? std::string("all") : std::to_string(n));
    return o.str();
  }
  if (f.id == 0x080) {
    std::uint8_t c = 0;
    if (co::parse_sync(f, c) != co::Parse::kOk) return "SYNC (malformed)";
    o << "SYNC" << (c != 0 ? " counter " + std::to_string(c) : std::string());
    return o.str();
  }
  if (fn == 0x080) {
    std::uint8_t n = 0;
    co::Emcy e;
    if (co::parse_emcy(f, n, e) != co::Parse::kOk) return "EMCY (malformed)";
    char b[160];
    (void)co::format_emcy(e, b);
    o << "EMCY node " << node << ": " << b;
    return o.str();
  }
  if (fn == 0x700) {
    std::uint8_t n = 0;
    co::NmtState s{};
    if (co::parse_heartbeat(f, n, s) != co::Parse::kOk) return "heartbeat (malformed)";
    o << (s == co::NmtState::kBootUp ? "boot-up node " + std::to_string(node) : "heartbeat node " + std::to_string(node) + " " + co::to_string(s));
    return o.str();
  }
  if (fn == 0x580 || fn == 0x600) {
    co::SdoMessage m;
    const bool to_server = fn == 0x600;
    const co::Parse p = co::parse_sdo(f, static_cast<std::uint8_t>(node), to_server, m);
    o << "SDO " << (to_server ? "request to" : "reply from") << " node " << node << ": ";
    if (p != co::Parse::kOk) {
      o << co::to_string(p);
      return o.str();
    }
    char obj[16];
    std::snprintf(obj, sizeof(obj), "0x%04X:%02X", m.index, m.subindex);
    using K = co::SdoMessage::Kind;
    switch (m.kind) {
      case K::kDownloadRequest: o << "write " << obj << " = " << hex(m.value, 1); break;
      case K::kDownloadAck: o << "write " << obj << " ok"; break;
      case K::kUploadRequest: o << "read " << obj; break;
      case K::kUploadResponse: o << "read " << obj << " = " << hex(m.value, 1); break;
      case K::kAbort: o << "abort " << obj << " " << hex(m.value) << " " << co::sdo_abort_text(m.value); break;
      case K::kInitiateDownloadSegmented: o << "segmented write " << obj << ", " << m.value << " bytes"; break;
      case K::kInitiateUploadSegmented: o << "segmented read " << obj << ", " << m.value << " bytes"; break;
      case K::kDownloadSegment:
      case K::kUploadSegment:
        o << "segment t=" << m.toggle << (m.last ? " last" : "") << " \"";
        for (int i = 0; i < m.segment_len; ++i) o << (m.segment[i] >= 32 && m.segment[i] < 127 ? static_cast<char>(m.segment[i]) : '.');
        o << "\"";
        break;
      case K::kDownloadSegmentAck: o << "segment ack t=" << m.toggle; break;
      case K::kUploadSegmentRequest: o << "segment request t=" << m.toggle; break;
      // Block transfer: the command frames (sub-block segments carry no command byte and are
      // shown as what their first byte would mean outside a sub-block).
      case K::kBlockDownloadInitiate: o << "block write " << obj << ", " << m.value << " bytes" << (m.crc ? ", crc" : ""); break;
      case K::kBlockDownloadResponse: o << "block write " << obj << " ok, blksize " << int(m.blksize); break;
      case K::kBlockUploadInitiate: o << "block read " << obj << ", blksize " << int(m.blksize) << (m.crc ? ", crc" : ""); break;
      case K::kBlockUploadResponse: o << "block read " << obj << ", " << m.value << " bytes"; break;
      case K::kBlockUploadStart: o << "block read start"; break;
      case K::kBlockDownloadAck:
      case K::kBlockUploadAck: o << "block ack seq " << int(m.seqno) << ", blksize " << int(m.blksize); break;
      case K::kBlockDownloadEnd:
      case K::kBlockUploadEnd: o << "block end, " << int(m.unused) << " unused, crc " << hex(m.crc16, 4); break;
      case K::kBlockDownloadEndResponse:
      case K::kBlockUploadEndResponse: o << "block end ok"; break;
      case K::kBlockDownloadSegment:
      case K::kBlockUploadSegment: o << "block segment " << int(m.seqno); break;
    }
    return o.str();
  }
  if (fn >= 0x180 && fn <= 0x500) {
    const int k = static_cast<int>((fn - 0x180) / 0x100);
    const bool tx = ((fn - 0x180) / 0x80) % 2 == 0;
    o << (tx ? "TPDO" : "RPDO") << (k + 1) << " node " << node << ":";
    for (unsigned i = 0; i < f.len; ++i) {
      char b[4];
      std::snprintf(b, sizeof(b), " %02X", f.data[i]);
      o << b;
    }
    return o.str();
  }
  return "unknown COB-ID";
}

bool parse_candump_line(const std::string& line, double& t, std::string& iface, CanFrame& f) {
  std::istringstream in(line);
  std::string ts, frame;
  if (!(in >> ts >> iface >> frame)) return false;
  if (ts.size() < 3 || ts.front() != '(' || ts.back() != ')') return false;
  t = std::stod(ts.substr(1, ts.size() - 2));
  const std::size_t h = frame.find('#');
  if (h == std::string::npos || h == 0) return false;
  f = CanFrame{};
  f.id = static_cast<std::uint32_t>(std::stoul(frame.substr(0, h), nullptr, 16));
  if (h > 3) f.flags |= CanFrame::kExtended;
  std::string data = frame.substr(h + 1);
  if (!data.empty() && data[0] == '#') {
    f.flags |= CanFrame::kFd;
    if (data.size() < 2) return false;
    const int fl = std::stoi(data.substr(1, 1), nullptr, 16);
    if ((fl & 1) != 0) f.flags |= CanFrame::kBrs;
    data = data.substr(2);
  }
  if (data == "R" || (!data.empty() && data[0] == 'R')) {
    f.flags |= CanFrame::kRemote;
    return true;
  }
  if (data.size() % 2 != 0 || data.size() / 2 > 64) return false;
  f.len = static_cast<std::uint8_t>(data.size() / 2);
  for (std::size_t i = 0; i < f.len; ++i) f.data[i] = static_cast<std::uint8_t>(std::stoul(data.substr(2 * i, 2), nullptr, 16));
  return true;
}

int dump(const std::string& file) {
  std::ifstream in(file);
  if (!in) throw std::runtime_error(file + ": cannot open the CAN log");
  std::string line;
  int n = 0;
  std::map<std::string, std::uint64_t> counts;
  while (std::getline(in, line)) {
    ++n;
    if (line.empty()) continue;
    double t = 0;
    std::string iface;
    CanFrame f;
    bool ok = false;
    try {
      ok = parse_candump_line(line, t, iface, f);
    } catch (const std::exception&) {
      ok = false;
    }
    if (!ok) throw std::runtime_error(file + ":" + std::to_string(n) + ": not a candump -L line: '" + line + "'");
    const std::string d = decode(f);
    ++counts[d.substr(0, d.find(' '))];
    char head[64];
    std::snprintf(head, sizeof(head), "%.6f %-6s %03X ", t, iface.c_str(), f.id);
    std::cout << head << d << "\n";
  }
  std::cout << "# " << n << " frames:";
  for (const auto& [k, v] : counts) std::cout << " " << k << " " << v;
  std::cout << "\n";
  return 0;
}

// ---- online commands
std::unique_ptr<comand::hal::SocketCanTransport> open_bus(const std::string& iface) {
  auto t = std::make_unique<comand::hal::SocketCanTransport>(comand::hal::SocketCanOptions{.interface = iface});
  const comand::hal::CanFilter all{0, 0, false};
  if (t->set_filters(std::span<const comand::hal::CanFilter>(&all, 1)) != comand::hal::CanStatus::kOk) {
    throw std::runtime_error(iface + ": setting the receive filter failed");
  }
  return t;
}

std::int64_t now_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

bool parse_object(const std::string& s, std::uint16_t& index, std::uint8_t& sub) {
  const std::size_t c = s.find(':');
  const auto i = eds::parse_integer(s.substr(0, c));
  const auto k = c == std::string::npos ? std::optional<std::uint64_t>(0) : eds::parse_integer(s.substr(c + 1));
  if (!i || !k || *i > 0xFFFF || *k > 0xFF) return false;
  index = static_cast<std::uint16_t>(*i);
  sub = static_cast<std::uint8_t>(*k);
  return true;
}

// Runs one SDO transfer to completion (or timeout).
co::SdoClient::Status transfer(comand::hal::CanTransport& bus, co::SdoClient& c) {
  while (c.status() == co::SdoClient::Status::kBusy) {
    CanFrame f;
    if (bus.receive(f, std::chrono::milliseconds(1)) == comand::hal::CanStatus::kOk) (void)c.on_frame(f);
    (void)c.poll(now_ns());
  }
  return c.status();
}

int sdo(const std::string& iface, int node, bool write, const std::string& object, const std::string& value, int size, int timeout_ms) {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  if (!parse_object(object, index, sub)) throw std::runtime_error("object '" + object + "': expected INDEX[:SUB], e.g. 0x6041 or 0x1018:2");
  auto bus = open_bus(iface);
  co::SdoClient c(*bus, static_cast<std::uint8_t>(node), static_cast<std::int64_t>(timeout_ms) * 1'000'000);
  if (write) {
    const auto v = eds::parse_integer(value);
    if (!v || *v > 0xFFFFFFFFULL) throw std::runtime_error("value '" + value + "': expected an integer (decimal or 0x hex)");
    (void)c.start_download(index, sub, static_cast<std::uint32_t>(*v), static_cast<std::uint8_t>(size), now_ns());
  } else {
    (void)c.start_upload(index, sub, now_ns());
  }
  const auto st = transfer(*bus, c);
  if (st != co::SdoClient::Status::kDone) {
    throw std::runtime_error("node " + std::to_string(node) + " " + object + ": " + co::to_string(st) + " " + hex(c.abort_code()) + " " +
                             co::sdo_abort_text(c.abort_code()));
  }
  if (write) {
    std::cout << "node " << node << " " << object << " written\n";
  } else {
    const auto d = c.data();
    bool printable = d.size() > 4 || c.segments() > 0;
    for (std::uint8_t b : d) printable = printable && (b >= 32 && b < 127);
    if (printable) {
      std::cout << std::string(reinterpret_cast<const char*>(d.data()), d.size()) << "\n";
    } else {
      std::cout << hex(c.value(), 2 * (c.value_size() == 0 ? 4 : c.value_size())) << " (" << c.value() << ")\n";
    }
  }
  return 0;
}

int nmt(const std::string& iface, const std::string& cmd, int node) {
  static const std::map<std::string, co::NmtCommand> cmds = {
      {"start", co::NmtCommand::kStart}, {"stop", co::NmtCommand::kStop}, {"preop", co::NmtCommand::kEnterPreOperational},
      {"reset", co::NmtCommand::kResetNode}, {"reset-comm", co::NmtCommand::kResetCommunication}};
  auto bus = open_bus(iface);
  if (bus->send(co::make_nmt(cmds.at(cmd), static_cast<std::uint8_t>(node))) != comand::hal::CanStatus::kOk) {
    throw std::runtime_error(iface + ": the NMT frame could not be sent");
  }
  std::cout << "NMT " << cmd << " sent to " << (node == 0 ? std::string("all nodes") : "node " + std::to_string(node)) << "\n";
  return 0;
}

int scan(const std::string& iface, int timeout_ms) {
  auto bus = open_bus(iface);
  std::vector<co::SdoClient> clients;
  clients.reserve(128);
  for (int n = 0; n < 128; ++n) clients.emplace_back(*bus, static_cast<std::uint8_t>(n), static_cast<std::int64_t>(timeout_ms) * 1'000'000);
  struct Found {
    std::map<int, std::uint32_t> values;  // step -> value
    int step = 0;
    bool alive = false;
    int nmt = -1;
  };
  std::vector<Found> found(128);
  const std::pair<std::uint16_t, std::uint8_t> steps[] = {{0x1000, 0}, {0x1018, 1}, {0x1018, 2}, {0x1018, 3}};
  for (int n = 1; n < 128; ++n) (void)clients[static_cast<std::size_t>(n)].start_upload(0x1000, 0, now_ns());
  const std::int64_t end_listen = now_ns() + 4LL * timeout_ms * 1'000'000 + 200'000'000;
  for (;;) {
    CanFrame f;
    while (bus->receive(f, std::chrono::milliseconds(1)) == comand::hal::CanStatus::kOk) {
      const unsigned node = f.id & 0x7F;
      if ((f.id & 0x780) == 0x700 && f.len == 1) found[node].nmt = f.data[0] & 0x7F;
      if ((f.id & 0x780) == 0x580) (void)clients[node].on_frame(f);
    }
    bool busy = false;
    const std::int64_t t = now_ns();
    for (int n = 1; n < 128; ++n) {
      auto& c = clients[static_cast<std::size_t>(n)];
      Found& r = found[static_cast<std::size_t>(n)];
      const auto st = c.poll(t);
      if (st == co::SdoClient::Status::kBusy) {
        busy = true;
        continue;
      }
      if (r.step >= 4) continue;
      if (st == co::SdoClient::Status::kDone) {
        r.alive = true;
        r.values[r.step] = c.value();
      } else if (st == co::SdoClient::Status::kAborted) {
        r.alive = true;
      }
      if (!r.alive) {
        r.step = 4;
        continue;
      }
      if (++r.step < 4) {
        (void)c.start_upload(steps[r.step].first, steps[r.step].second, t);
        busy = true;
      }
    }
    if (!busy && t > end_listen) break;
  }
  int count = 0;
  for (int n = 1; n < 128; ++n) {
    const Found& r = found[static_cast<std::size_t>(n)];
    if (!r.alive && r.nmt < 0) continue;
    ++count;
    std::cout << "node " << n << ": ";
    std::cout << (r.nmt < 0 ? "no heartbeat" : co::to_string(static_cast<co::NmtState>(r.nmt)));
    auto v = [&](int k) { return r.values.count(k) != 0 ? hex(r.values.at(k)) : std::string("?"); };
    std::cout << ", device type " << v(0);
    if (r.values.count(0) != 0) std::cout << " (profile " << (r.values.at(0) & 0xFFFF) << ")";
    std::cout << ", vendor " << v(1) << ", product " << v(2) << ", revision " << v(3) << "\n";
  }
  std::cout << count << " node(s) on " << iface << "\n";
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"coman-can: CANopen bus and device description tools"};
  app.require_subcommand(1);
  app.footer("Exit codes: 0 ok, 1 bad input (file, interface, object or a device's answer), 2 bad command line.");
  comand::tools::init_app(app, "coman-can");
  std::string file, iface, object, value, nmt_cmd;
  int node = 0, size = 4, timeout_ms = 100;
  auto* e = app.add_subcommand("eds", "device descriptions (EDS/DCF)");
  e->require_subcommand(1);
  auto* info = e->add_subcommand("info", "identity, device type, PDOs and CiA 402 objects of an EDS/DCF");
  info->add_option("FILE", file, "EDS or DCF file")->required();
  auto* d = app.add_subcommand("dump", "decode a candump -L log as CANopen");
  d->add_option("FILE", file, "log file (comand --can-log, candump -L)")->required();
  auto* sc = app.add_subcommand("scan", "find nodes 1..127: NMT state, 0x1000, 0x1018");
  sc->add_option("-i,--interface", iface, "SocketCAN interface")->required();
  sc->add_option("--timeout-ms", timeout_ms, "SDO timeout per request")->check(CLI::Range(1, 10000));
  auto* s = app.add_subcommand("sdo", "read or write one object by SDO");
  s->require_subcommand(1);
  auto* rd = s->add_subcommand("read", "SDO upload");
  auto* wr = s->add_subcommand("write", "SDO download (expedited)");
  for (auto* c : {rd, wr}) {
    c->add_option("-i,--interface", iface, "SocketCAN interface")->required();
    c->add_option("-n,--node", node, "node id")->required()->check(CLI::Range(1, 127));
    c->add_option("OBJECT", object, "INDEX[:SUB], e.g. 0x1018:2")->required();
    c->add_option("--timeout-ms", timeout_ms, "SDO timeout")->check(CLI::Range(1, 10000));
  }
  wr->add_option("VALUE", value, "integer")->required();
  wr->add_option("--size", size, "bytes")->check(CLI::IsMember({1, 2, 4}));
  auto* n = app.add_subcommand("nmt", "send an NMT command");
  n->add_option("-i,--interface", iface, "SocketCAN interface")->required();
  n->add_option("COMMAND", nmt_cmd, "start, stop, preop, reset, reset-comm")->required()->check(CLI::IsMember({"start", "stop", "preop", "reset", "reset-comm"}));
  n->add_option("-n,--node", node, "node id, 0 = all")->check(CLI::Range(0, 127));
  if (const auto rc = comand::tools::parse(app, "coman-can", argc, argv)) return *rc;
  try {
    if (*info) return eds_info(file);
    if (*d) return dump(file);
    if (*sc) return scan(iface, timeout_ms);
    if (*rd) return sdo(iface, node, false, object, value, size, timeout_ms);
    if (*wr) return sdo(iface, node, true, object, value, size, timeout_ms);
    if (*n) return nmt(iface, nmt_cmd, node);
  } catch (const std::exception& ex) {
    std::cerr << "coman-can: " << ex.what() << "\n";
    return comand::tools::kExitInput;
  }
  return comand::tools::kExitUsage;
}
