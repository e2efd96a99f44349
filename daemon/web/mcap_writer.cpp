#include "daemon/web/mcap_writer.hpp"

#include <boost/crc.hpp>
#include <cmath>
#include <fstream>
#include <map>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

// runtime.hpp (through foxglove_protocol.hpp) first: control/footstep_mpc.hpp before side.hpp.
#include "daemon/web/foxglove_protocol.hpp"
#include "daemon/web/viewer_source.hpp"

namespace comand::daemon::web {

namespace {

using nlohmann::json;

// MCAP opcodes (https://mcap.dev/spec).
constexpr std::uint8_t kHeader = 0x01, kFooter = 0x02, kSchema = 0x03, kChannel = 0x04, kMessage = 0x05,
                       kChunk = 0x06, kMessageIndex = 0x07, kChunkIndex = 0x08, kStatistics = 0x0B,
                       kSummaryOffset = 0x0E, kDataEnd = 0x0F;
// A chunk is closed once its records reach this size (uncompressed: readers need no codec).
constexpr std::size_t kChunkBytes = std::size_t{1} << 20;
constexpr std::string_view kMagic("\x89MCAP0\r\n", 8);

// Little-endian record content.
class Bytes {
 public:
  void u8(std::uint8_t v) { s_.push_back(static_cast<char>(v)); }
  void u16(std::uint16_t v) { le(v, 2); }
  void u32(std::uint32_t v) { le(v, 4); }
  void u64(std::uint64_t v) { le(v, 8); }
  void str(std::string_view v) {
    u32(static_cast<std::uint32_t>(v.size()));
    s_.append(v);
  }
  void raw(std::string_view v) { s_.append(v); }
  // One record (opcode, content length, content) inside this buffer (a chunk's records).
  void record(std::uint8_t op, const Bytes& content) {
    u8(op);
    u64(content.data().size());
    raw(content.data());
  }
  void clear() noexcept { s_.clear(); }
  [[nodiscard]] std::size_t size() const noexcept { return s_.size(); }
  [[nodiscard]] const std::string& data() const noexcept { return s_; }

 private:
  void le(std::uint64_t v, int n) {
    for (int i = 0; i < n; ++i) s_.push_back(static_cast<char>((v >> (8 * i)) & 0xFFU));
  }
  std::string s_;
};

class File {
 public:
  explicit File(const std::filesystem::path& p) : path_(p), out_(p, std::ios::binary | std::ios::trunc) {
    if (!out_) throw std::runtime_error("MCAP export: cannot open '" + p.string() + "' for writing");
  }
  void write(std::string_view b) {
    out_.write(b.data(), static_cast<std::streamsize>(b.size()));
    if (!out_) throw std::runtime_error("MCAP export: cannot write '" + path_.string() + "'");
    crc_.process_bytes(b.data(), b.size());
    pos_ += b.size();
  }
  // One record: opcode, content length (u64), content.
  void record(std::uint8_t op, const Bytes& content) {
    Bytes head;
    head.u8(op);
    head.u64(content.data().size());
    write(head.data());
    write(content.data());
  }
  [[nodiscard]] std::uint64_t pos() const noexcept { return pos_; }
  // CRC-32 of the bytes since the last reset.
  [[nodiscard]] std::uint32_t crc() const noexcept { return crc_.checksum(); }
  void reset_crc() { crc_.reset(); }
  void close() {
    out_.close();
    if (!out_) throw std::runtime_error("MCAP export: cannot write '" + path_.string() + "'");
  }

 private:
  std::filesystem::path path_;
  std::ofstream out_;
  boost::crc_32_type crc_;
  std::uint64_t pos_ = 0;
};

struct ChannelDef {
  std::uint16_t id;
  std::string topic, schema_name, schema;
};

Bytes schema_record(const ChannelDef& c) {
  Bytes b;
  b.u16(c.id);  // one schema per channel, same id
  b.str(c.schema_name);
  b.str("jsonschema");
  b.str(c.schema);
  return b;
}

Bytes channel_record(const ChannelDef& c) {
  Bytes b;
  b.u16(c.id);
  b.u16(c.id);
  b.str(c.topic);
  b.str("json");
  b.u32(0);  // metadata: empty map
  return b;
}

}  // namespace

McapExportStats export_mcap(const TelemetryLog& log, const control::Robot& robot,
                            const std::filesystem::path& path, double rate_hz) {
  if (!(rate_hz >= 0.0)) throw std::invalid_argument("MCAP export: rate " + std::to_string(rate_hz) + " Hz: expected >= 0");
  if (log.records.empty()) throw std::runtime_error("MCAP export: the log has no records");
  // The viewer's channels, their topics and schemas as advertised to Foxglove clients.
  std::vector<ChannelDef> channels;
  const json advertised = advertise_channels();  // named: a temporary's member would dangle in the loop
  for (const json& c : advertised["channels"]) {
    channels.push_back({c["id"].get<std::uint16_t>(), c["topic"].get<std::string>(), c["schemaName"].get<std::string>(),
                        c["schema"].get<std::string>()});
  }
  const auto id_of = [&](Channel ch) { return static_cast<std::uint16_t>(ch); };

  File f(path);
  f.write(kMagic);
  Bytes header;
  header.str("");  // profile: none (JSON messages, no ROS)
  header.str("comand coman-view");
  f.record(kHeader, header);
  for (const auto& c : channels) f.record(kSchema, schema_record(c));
  for (const auto& c : channels) f.record(kChannel, channel_record(c));

  SceneBuilder scene(robot);
  const double t0 = log.records.front().time_s;
  const double base_s = log.start_unix_s > 0.0 ? log.start_unix_s : t0;
  McapExportStats stats;
  std::map<std::uint16_t, std::uint64_t> per_channel;
  std::uint32_t sequence = 0;
  std::uint64_t first_ns = 0, last_ns = 0;

  // Chunks (uncompressed) of Message records, each followed by one MessageIndex per channel; the
  // summary gets a ChunkIndex per chunk (what indexed readers seek with).
  struct ChunkIndex {
    std::uint64_t start_ns, end_ns, offset, length, uncompressed;
    std::map<std::uint16_t, std::uint64_t> index_offsets;
    std::uint64_t index_length;
  };
  std::vector<ChunkIndex> chunk_indexes;
  Bytes chunk;
  std::map<std::uint16_t, std::vector<std::pair<std::uint64_t, std::uint64_t>>> chunk_messages;  // time, offset
  std::uint64_t chunk_start_ns = 0, chunk_end_ns = 0;
  const auto flush_chunk = [&] {
    if (chunk.size() == 0) return;
    boost::crc_32_type crc;
    crc.process_bytes(chunk.data().data(), chunk.size());
    Bytes c;
    c.u64(chunk_start_ns);
    c.u64(chunk_end_ns);
    c.u64(chunk.size());
    c.u32(crc.checksum());
    c.str("");  // compression: none
    c.u64(chunk.size());
    c.raw(chunk.data());
    ChunkIndex ix{chunk_start_ns, chunk_end_ns, f.pos(), 0, chunk.size(), {}, 0};
    f.record(kChunk, c);
    ix.length = f.pos() - ix.offset;
    const std::uint64_t index_start = f.pos();
    for (const auto& [channel, entries] : chunk_messages) {
      Bytes m;
      m.u16(channel);
      m.u32(static_cast<std::uint32_t>(entries.size() * 16));
      for (const auto& [t, off] : entries) {
        m.u64(t);
        m.u64(off);
      }
      ix.index_offsets[channel] = f.pos();
      f.record(kMessageIndex, m);
    }
    ix.index_length = f.pos() - index_start;
    chunk_indexes.push_back(std::move(ix));
    chunk.clear();
    chunk_messages.clear();
  };

  double next_t = -1e300;
  for (const TelemetryRecord& r : log.records) {
    if (rate_hz > 0.0) {  // at most one record per period (after a gap: from the next record on)
      if (r.time_s < next_t - 1e-9) continue;
      const double period = 1.0 / rate_hz;
      next_t = next_t + period > r.time_s ? next_t + period : r.time_s + period;
    }
    const auto ns = static_cast<std::uint64_t>(std::llround((base_s + (r.time_s - t0)) * 1e9));
    if (stats.records == 0) first_ns = ns;
    last_ns = ns;
    ++stats.records;
    std::vector<std::pair<std::uint16_t, std::string>> messages;
    messages.emplace_back(id_of(Channel::kTransforms), scene.transforms(r).dump());
    const json truth = scene.truth_transforms(r);
    if (!truth.is_null()) messages.emplace_back(id_of(Channel::kTruth), truth.dump());
    messages.emplace_back(id_of(Channel::kScene), scene.scene(r).dump());
    messages.emplace_back(id_of(Channel::kState), scene.state(r, replay_status(r)).dump());
    if (chunk.size() == 0) chunk_start_ns = ns;
    chunk_end_ns = ns;
    for (const auto& [channel, payload] : messages) {
      Bytes m;
      m.u16(channel);
      m.u32(sequence++);
      m.u64(ns);  // log time
      m.u64(ns);  // publish time
      m.raw(payload);
      chunk_messages[channel].emplace_back(ns, chunk.size());
      chunk.record(kMessage, m);
      ++per_channel[channel];
      ++stats.messages;
    }
    if (chunk.size() >= kChunkBytes) flush_chunk();
  }
  flush_chunk();
  stats.chunks = chunk_indexes.size();
  // Data end: the CRC-32 of everything before it (magic, header, data records).
  Bytes data_end;
  data_end.u32(f.crc());
  f.record(kDataEnd, data_end);

  // Summary: schemas, channels, statistics, chunk indexes, each group indexed by a summary offset.
  f.reset_crc();
  const std::uint64_t summary_start = f.pos();
  struct Group {
    std::uint8_t op;
    std::uint64_t start, length;
  };
  std::vector<Group> groups;
  std::uint64_t at = f.pos();
  for (const auto& c : channels) f.record(kSchema, schema_record(c));
  groups.push_back({kSchema, at, f.pos() - at});
  at = f.pos();
  for (const auto& c : channels) f.record(kChannel, channel_record(c));
  groups.push_back({kChannel, at, f.pos() - at});
  at = f.pos();
  Bytes st;
  st.u64(stats.messages);
  st.u16(static_cast<std::uint16_t>(channels.size()));  // schemas
  st.u32(static_cast<std::uint32_t>(channels.size()));
  st.u32(0);  // attachments
  st.u32(0);  // metadata
  st.u32(static_cast<std::uint32_t>(chunk_indexes.size()));
  st.u64(first_ns);
  st.u64(last_ns);
  st.u32(static_cast<std::uint32_t>(per_channel.size() * (2 + 8)));
  for (const auto& [channel, n] : per_channel) {
    st.u16(channel);
    st.u64(n);
  }
  f.record(kStatistics, st);
  groups.push_back({kStatistics, at, f.pos() - at});
  at = f.pos();
  for (const ChunkIndex& ix : chunk_indexes) {
    Bytes c;
    c.u64(ix.start_ns);
    c.u64(ix.end_ns);
    c.u64(ix.offset);
    c.u64(ix.length);
    c.u32(static_cast<std::uint32_t>(ix.index_offsets.size() * (2 + 8)));
    for (const auto& [channel, off] : ix.index_offsets) {
      c.u16(channel);
      c.u64(off);
    }
    c.u64(ix.index_length);
    c.str("");             // compression
    c.u64(ix.uncompressed);  // compressed size (= uncompressed)
    c.u64(ix.uncompressed);
    f.record(kChunkIndex, c);
  }
  if (!chunk_indexes.empty()) groups.push_back({kChunkIndex, at, f.pos() - at});
  const std::uint64_t summary_offset_start = f.pos();
  for (const Group& g : groups) {
    Bytes o;
    o.u8(g.op);
    o.u64(g.start);
    o.u64(g.length);
    f.record(kSummaryOffset, o);
  }
  // Footer: its summary CRC covers the summary and summary offset sections and the footer up to
  // (without) the CRC field.
  Bytes prefix;
  prefix.u8(kFooter);
  prefix.u64(8 + 8 + 4);
  prefix.u64(summary_start);
  prefix.u64(summary_offset_start);
  f.write(prefix.data());
  Bytes crc;
  crc.u32(f.crc());
  f.write(crc.data());
  f.write(kMagic);
  stats.bytes = f.pos();
  f.close();
  return stats;
}

}  // namespace comand::daemon::web
