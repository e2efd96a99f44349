#include "hal/eds.hpp"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace comand::hal::eds {

const char* data_type_name(std::uint16_t t) noexcept {
  switch (t) {
    case type::kBoolean: return "BOOLEAN";
    case type::kInteger8: return "INTEGER8";
    case type::kInteger16: return "INTEGER16";
    case type::kInteger32: return "INTEGER32";
    case type::kUnsigned8: return "UNSIGNED8";
    case type::kUnsigned16: return "UNSIGNED16";
    case type::kUnsigned32: return "UNSIGNED32";
    case type::kReal32: return "REAL32";
    case type::kVisibleString: return "VISIBLE_STRING";
    case type::kOctetString: return "OCTET_STRING";
    case type::kUnicodeString: return "UNICODE_STRING";
    case 0x000C: return "TIME_OF_DAY";
    case 0x000D: return "TIME_DIFFERENCE";
    case type::kDomain: return "DOMAIN";
    case 0x0010: return "INTEGER24";
    case type::kReal64: return "REAL64";
    case 0x0012: return "INTEGER40";
    case 0x0013: return "INTEGER48";
    case 0x0014: return "INTEGER56";
    case type::kInteger64: return "INTEGER64";
    case 0x0016: return "UNSIGNED24";
    case 0x0018: return "UNSIGNED40";
    case 0x0019: return "UNSIGNED48";
    case 0x001A: return "UNSIGNED56";
    case type::kUnsigned64: return "UNSIGNED64";
    default: return "?";
  }
}

unsigned data_type_bits(std::uint16_t t) noexcept {
  switch (t) {
    case type::kBoolean: return 1;
    case type::kInteger8: case type::kUnsigned8: return 8;
    case type::kInteger16: case type::kUnsigned16: return 16;
    case 0x0010: case 0x0016: return 24;
    case type::kInteger32: case type::kUnsigned32: case type::kReal32: return 32;
    case 0x0012: case 0x0018: return 40;
    case 0x000C: case 0x000D: case 0x0013: case 0x0019: return 48;
    case 0x0014: case 0x001A: return 56;
    case type::kInteger64: case type::kUnsigned64: case type::kReal64: return 64;
    default: return 0;
  }
}

const char* to_string(Access a) noexcept {
  switch (a) {
    case Access::kRo: return "ro";
    case Access::kWo: return "wo";
    case Access::kRw: return "rw";
    case Access::kRwr: return "rwr";
    case Access::kRww: return "rww";
    case Access::kConst: return "const";
  }
  return "?";
}

namespace {

std::string trim(const std::string& s) {
  std::size_t b = 0, e = s.size();
  while (b < e && std::isspace(static_cast<unsigned char>(s[b])) != 0) ++b;
  while (e > b && std::isspace(static_cast<unsigned char>(s[e - 1])) != 0) --e;
  return s.substr(b, e - b);
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

std::string hex4(std::uint16_t v) {
  char b[8];
  std::snprintf(b, sizeof(b), "%04X", v);
  return b;
}

struct Value {
  std::string text;
  int line = 0;
};
struct Section {
  std::string name;  // as written
  int line = 0;
  std::map<std::string, Value> keys;  // lower-case key
};

class Reader {
 public:
  Reader(const std::string& text, std::string source) : source_(std::move(source)) {
    std::istringstream in(text);
    std::string raw;
    int line = 0;
    Section* cur = nullptr;
    while (std::getline(in, raw)) {
      ++line;
      if (line == 1 && raw.size() >= 3 && static_cast<unsigned char>(raw[0]) == 0xEF &&
          static_cast<unsigned char>(raw[1]) == 0xBB && static_cast<unsigned char>(raw[2]) == 0xBF) {
        raw.erase(0, 3);  // UTF-8 byte order mark
      }
      const std::string s = trim(raw);
      if (s.empty() || s[0] == ';') continue;
      if (s[0] == '[') {
        if (s.back() != ']' || s.size() < 3) fail(line, "", "malformed section header '" + s + "': expected [name]");
        const std::string name = trim(s.substr(1, s.size() - 2));
        const std::string key = lower(name);
        auto [it, inserted] = sections_.try_emplace(key);
        if (!inserted) {
          fail(line, "", "section [" + name + "] appears twice (first at line " + std::to_string(it->second.line) + ")");
        }
        it->second.name = name;
        it->second.line = line;
        cur = &it->second;
        continue;
      }
      const std::size_t eq = s.find('=');
      if (eq == std::string::npos) {
        fail(line, cur != nullptr ? cur->name : "", "expected 'key=value' or '[section]', found '" + s + "'");
      }
      if (cur == nullptr) fail(line, "", "'" + s + "' before the first [section]");
      const std::string key = trim(s.substr(0, eq));
      if (key.empty()) fail(line, cur->name, "empty key in '" + s + "'");
      auto [it, inserted] = cur->keys.try_emplace(lower(key), Value{trim(s.substr(eq + 1)), line});
      if (!inserted) {
        fail(line, cur->name, "key '" + key + "' appears twice (first at line " + std::to_string(it->second.line) + ")");
      }
    }
  }

  [[noreturn]] void fail(int line, const std::string& section, const std::string& what) const {
    throw std::runtime_error(source_ + ":" + std::to_string(line) + ": " +
                             (section.empty() ? std::string() : "[" + section + "] ") + what);
  }

  const Section* section(const std::string& name) const {
    auto it = sections_.find(lower(name));
    return it == sections_.end() ? nullptr : &it->second;
  }
  const std::map<std::string, Section>& sections() const { return sections_; }
  const std::string& source() const { return source_; }

  const Value* key(const Section& s, const std::string& k) const {
    auto it = s.keys.find(lower(k));
    return it == s.keys.end() ? nullptr : &it->second;
  }
  std::string str(const Section& s, const std::string& k) const {
    const Value* v = key(s, k);
    return v == nullptr ? std::string() : v->text;
  }
  std::optional<std::uint64_t> integer(const Section& s, const std::string& k, bool required,
                                       const std::string& expected = "an integer") const {
    const Value* v = key(s, k);
    if (v == nullptr || v->text.empty()) {
      if (required) fail(s.line, s.name, "key '" + k + "' is missing: expected " + expected);
      return std::nullopt;
    }
    const auto n = parse_integer(v->text);
    if (!n) fail(v->line, s.name, "key '" + k + "' = '" + v->text + "': expected " + expected);
    return n;
  }

 private:
  std::string source_;
  std::map<std::string, Section> sections_;
};

bool is_hex(const std::string& s) {
  return !s.empty() && std::all_of(s.begin(), s.end(), [](char c) { return std::isxdigit(static_cast<unsigned char>(c)) != 0; });
}

Access parse_access(const Reader& r, const Section& s) {
  const Value* v = r.key(s, "AccessType");
  if (v == nullptr) r.fail(s.line, s.name, "key 'AccessType' is missing: expected ro, wo, rw, rwr, rww or const");
  const std::string a = lower(v->text);
  if (a == "ro") return Access::kRo;
  if (a == "wo") return Access::kWo;
  if (a == "rw") return Access::kRw;
  if (a == "rwr") return Access::kRwr;
  if (a == "rww") return Access::kRww;
  if (a == "const") return Access::kConst;
  r.fail(v->line, s.name, "key 'AccessType' = '" + v->text + "': expected ro, wo, rw, rwr, rww or const");
}

bool parse_bool(const Reader& r, const Section& s, const std::string& k) {
  const auto n = r.integer(s, k, false, "0 or 1");
  if (!n) return false;
  if (*n > 1) r.fail(r.key(s, k)->line, s.name, "key '" + k + "' = '" + r.key(s, k)->text + "': expected 0 or 1");
  return *n == 1;
}

// A VAR entry from its section (or from the ARRAY's section for CompactSubObj entries).
Entry parse_var(const Reader& r, const Section& s, std::uint16_t index, std::uint8_t sub) {
  Entry e;
  e.index = index;
  e.sub = sub;
  e.line = s.line;
  e.name = r.str(s, "ParameterName");
  if (e.name.empty()) r.fail(s.line, s.name, "key 'ParameterName' is missing: expected the object's name");
  const auto dt = r.integer(s, "DataType", true, "a CiA 301 data type index such as 0x0007");
  if (*dt == 0 || *dt > 0xFFFF) r.fail(r.key(s, "DataType")->line, s.name, "key 'DataType' = '" + r.str(s, "DataType") + "': expected a data type index 0x0001..0xFFFF");
  e.data_type = static_cast<std::uint16_t>(*dt);
  e.access = parse_access(r, s);
  e.default_value = r.str(s, "DefaultValue");
  e.parameter_value = r.str(s, "ParameterValue");
  e.low_limit = r.str(s, "LowLimit");
  e.high_limit = r.str(s, "HighLimit");
  e.pdo_mapping = parse_bool(r, s, "PDOMapping");
  const bool numeric = e.bits() > 0 && e.data_type != type::kReal32 && e.data_type != type::kReal64;
  for (const char* k : {"DefaultValue", "ParameterValue", "LowLimit", "HighLimit"}) {
    const Value* v = r.key(s, k);
    if (numeric && v != nullptr && !v->text.empty() && !parse_integer(v->text, 1)) {
      r.fail(v->line, s.name, std::string("key '") + k + "' = '" + v->text + "': expected an integer for " +
                                  data_type_name(e.data_type) + " (decimal, 0x hex, or $NODEID+n)");
    }
  }
  return e;
}

void parse_object_lists(const Reader& r, DeviceDescription& d) {
  for (const char* list : {"MandatoryObjects", "OptionalObjects", "ManufacturerObjects"}) {
    const Section* s = r.section(list);
    if (s == nullptr) continue;
    const auto count = r.integer(*s, "SupportedObjects", true, "the number of objects listed");
    for (std::uint64_t i = 1; i <= *count; ++i) {
      const std::string k = std::to_string(i);
      const Value* v = r.key(*s, k);
      if (v == nullptr) {
        r.fail(s->line, s->name, "SupportedObjects=" + std::to_string(*count) + " but key '" + k + "' is missing");
      }
      const auto index = parse_integer(v->text);
      if (!index || *index == 0 || *index > 0xFFFF) r.fail(v->line, s->name, "key '" + k + "' = '" + v->text + "': expected an object index");
      if (d.objects.find(static_cast<std::uint16_t>(*index)) == d.objects.end()) {
        r.fail(v->line, s->name, k + "=" + v->text + " lists object 0x" + hex4(static_cast<std::uint16_t>(*index)) +
                                     " but there is no section [" + hex4(static_cast<std::uint16_t>(*index)) + "]");
      }
    }
  }
}

}  // namespace

std::optional<std::uint64_t> parse_integer(const std::string& text, int node_id) {
  std::string s;
  for (char c : text) {
    if (std::isspace(static_cast<unsigned char>(c)) == 0) s += c;
  }
  if (s.empty()) return std::nullopt;
  std::uint64_t total = 0;
  std::size_t p = 0;
  bool first = true;
  while (p <= s.size()) {
    const std::size_t q = std::min(s.find('+', p), s.size());
    std::string term = s.substr(p, q - p);
    if (term.empty()) return std::nullopt;
    std::uint64_t v = 0;
    if (lower(term) == "$nodeid") {
      v = static_cast<std::uint64_t>(node_id);
    } else {
      bool neg = false;
      if (term[0] == '-') {
        if (!first) return std::nullopt;
        neg = true;
        term.erase(0, 1);
      }
      int base = 10;
      std::size_t start = 0;
      if (term.size() > 2 && term[0] == '0' && (term[1] == 'x' || term[1] == 'X')) {
        base = 16;
        start = 2;
      } else if (term.size() > 1 && term[0] == '0') {
        base = 8;
        start = 1;
      }
      if (start >= term.size()) return std::nullopt;
      for (std::size_t i = start; i < term.size(); ++i) {
        const char c = static_cast<char>(std::tolower(static_cast<unsigned char>(term[i])));
        int digit = -1;
        if (c >= '0' && c <= '9') digit = c - '0';
        if (c >= 'a' && c <= 'f') digit = 10 + c - 'a';
        if (digit < 0 || digit >= base) return std::nullopt;
        if (v > (std::numeric_limits<std::uint64_t>::max() - static_cast<std::uint64_t>(digit)) / static_cast<std::uint64_t>(base)) {
          return std::nullopt;
        }
        v = v * static_cast<std::uint64_t>(base) + static_cast<std::uint64_t>(digit);
      }
      if (neg) v = ~v + 1;  // two's complement
    }
    total += v;
    first = false;
    p = q + 1;
    if (q == s.size()) break;
  }
  return total;
}

DeviceDescription parse(const std::string& text, const std::string& source) {
  const Reader r(text, source);
  DeviceDescription d;
  d.source = source;
  if (const Section* s = r.section("FileInfo")) {
    d.file_description = r.str(*s, "Description");
    d.created_by = r.str(*s, "CreatedBy");
    d.eds_version = r.str(*s, "EDSVersion");
  }
  const Section* di = r.section("DeviceInfo");
  if (di == nullptr) r.fail(1, "", "no [DeviceInfo] section: not a CiA 306 EDS/DCF");
  d.device.vendor_name = r.str(*di, "VendorName");
  d.device.product_name = r.str(*di, "ProductName");
  d.device.order_code = r.str(*di, "OrderCode");
  auto u32 = [&](const char* k) -> std::optional<std::uint32_t> {
    const auto v = r.integer(*di, k, false, "an UNSIGNED32");
    if (v && *v > 0xFFFFFFFFULL) r.fail(r.key(*di, k)->line, di->name, std::string("key '") + k + "' = '" + r.str(*di, k) + "': expected an UNSIGNED32");
    if (!v) return std::nullopt;
    return static_cast<std::uint32_t>(*v);
  };
  d.device.vendor_number = u32("VendorNumber");
  d.device.product_number = u32("ProductNumber");
  d.device.revision_number = u32("RevisionNumber");
  for (int k : {10, 20, 50, 125, 250, 500, 800, 1000}) {
    if (parse_bool(r, *di, "BaudRate_" + std::to_string(k))) d.device.baud_rates_kbit.push_back(k);
  }
  if (const auto g = r.integer(*di, "Granularity", false, "0..64")) d.device.granularity = static_cast<int>(*g);
  if (const auto n = r.integer(*di, "NrOfRXPDO", false, "0..512")) d.device.nr_rx_pdo = static_cast<int>(*n);
  if (const auto n = r.integer(*di, "NrOfTXPDO", false, "0..512")) d.device.nr_tx_pdo = static_cast<int>(*n);
  d.device.lss_supported = parse_bool(r, *di, "LSS_Supported");

  const Section* dc = r.section("DeviceComissioning");
  if (dc == nullptr) dc = r.section("DeviceCommissioning");
  if (dc != nullptr) {
    d.dcf = true;
    if (const auto n = r.integer(*dc, "NodeID", false, "a node id 1..127")) {
      if (*n < 1 || *n > 127) r.fail(r.key(*dc, "NodeID")->line, dc->name, "key 'NodeID' = '" + r.str(*dc, "NodeID") + "': expected a node id 1..127");
      d.commissioning.node_id = static_cast<int>(*n);
    }
    d.commissioning.node_name = r.str(*dc, "NodeName");
    if (const auto b = r.integer(*dc, "Baudrate", false, "kbit/s")) d.commissioning.baudrate_kbit = static_cast<int>(*b);
  }

  // Objects: [XXXX] sections, then their [XXXXsubY] sections.
  for (const auto& [key, s] : r.sections()) {
    if (key.size() != 4 || !is_hex(key)) continue;
    const auto index = static_cast<std::uint16_t>(std::stoul(key, nullptr, 16));
    Object o;
    o.index = index;
    o.line = s.line;
    o.name = r.str(s, "ParameterName");
    if (o.name.empty()) r.fail(s.line, s.name, "key 'ParameterName' is missing: expected the object's name");
    // ObjectType defaults to VAR (CiA 306); a section without it but with sub-indices is read as
    // a RECORD, as some vendor tools write them.
    const bool has_subs = r.key(s, "SubNumber") != nullptr || r.key(s, "CompactSubObj") != nullptr;
    const auto ot = r.integer(s, "ObjectType", false, "0x7 (VAR), 0x8 (ARRAY) or 0x9 (RECORD)").value_or(has_subs ? 9 : 7);
    if (ot != 2 && ot != 5 && ot != 6 && ot != 7 && ot != 8 && ot != 9) {
      r.fail(r.key(s, "ObjectType")->line, s.name, "key 'ObjectType' = '" + r.str(s, "ObjectType") + "': expected 0x7 (VAR), 0x8 (ARRAY), 0x9 (RECORD), 0x2 (DOMAIN), 0x5 or 0x6");
    }
    o.type = static_cast<ObjectType>(ot);
    if (o.type == ObjectType::kVar || o.type == ObjectType::kDomain || o.type == ObjectType::kDefType) {
      Entry e = parse_var(r, s, index, 0);
      if (!e.parameter_value.empty()) d.dcf = true;
      o.subs.emplace(0, std::move(e));
    } else {
      const auto compact = r.integer(s, "CompactSubObj", false, "1..254");
      if (compact && *compact > 0) {
        if (*compact > 254) r.fail(r.key(s, "CompactSubObj")->line, s.name, "key 'CompactSubObj' = '" + r.str(s, "CompactSubObj") + "': expected 1..254");
        Entry e0;
        e0.index = index;
        e0.name = "Highest sub-index supported";
        e0.data_type = type::kUnsigned8;
        e0.access = Access::kRo;
        e0.default_value = std::to_string(*compact);
        e0.line = s.line;
        o.subs.emplace(0, e0);
        const Entry proto = parse_var(r, s, index, 1);
        for (std::uint64_t k = 1; k <= *compact; ++k) {
          Entry e = proto;
          e.sub = static_cast<std::uint8_t>(k);
          e.name = o.name + " " + std::to_string(k);
          o.subs.emplace(e.sub, e);
        }
      } else {
        const auto n = r.integer(s, "SubNumber", true, "the number of sub-indices (or CompactSubObj)");
        for (const auto& [skey, ss] : r.sections()) {
          if (skey.size() < 8 || skey.compare(0, 4, key) != 0 || skey.compare(4, 3, "sub") != 0) continue;
          const std::string sub_text = skey.substr(7);
          if (!is_hex(sub_text) || sub_text.size() > 2) r.fail(ss.line, ss.name, "expected a section name [" + hex4(index) + "subN] with N in hex 0..FE");
          const auto sub = static_cast<std::uint8_t>(std::stoul(sub_text, nullptr, 16));
          Entry e = parse_var(r, ss, index, sub);
          if (!e.parameter_value.empty()) d.dcf = true;
          o.subs.emplace(sub, std::move(e));
        }
        if (o.subs.size() != *n) {
          r.fail(r.key(s, "SubNumber")->line, s.name, "SubNumber=" + std::to_string(*n) + " but " +
                                                          std::to_string(o.subs.size()) + " [" + hex4(index) + "subN] sections found");
        }
      }
    }
    d.objects.emplace(index, std::move(o));
  }
  // Sub-sections without their object.
  for (const auto& [key, s] : r.sections()) {
    if (key.size() >= 8 && is_hex(key.substr(0, 4)) && key.compare(4, 3, "sub") == 0) {
      const auto index = static_cast<std::uint16_t>(std::stoul(key.substr(0, 4), nullptr, 16));
      if (d.objects.find(index) == d.objects.end()) {
        r.fail(s.line, s.name, "sub-index section without its object section [" + hex4(index) + "]");
      }
    }
  }
  parse_object_lists(r, d);
  return d;
}

DeviceDescription load(const std::filesystem::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw std::runtime_error(file.string() + ": cannot open EDS/DCF file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse(ss.str(), file.string());
}

const Object* DeviceDescription::object(std::uint16_t index) const noexcept {
  auto it = objects.find(index);
  return it == objects.end() ? nullptr : &it->second;
}

const Entry* DeviceDescription::find(std::uint16_t index, std::uint8_t sub) const noexcept {
  const Object* o = object(index);
  if (o == nullptr) return nullptr;
  auto it = o->subs.find(sub);
  return it == o->subs.end() ? nullptr : &it->second;
}

std::optional<std::uint64_t> DeviceDescription::value(std::uint16_t index, std::uint8_t sub, int node_id) const {
  const Entry* e = find(index, sub);
  if (e == nullptr) return std::nullopt;
  const std::string& v = e->parameter_value.empty() ? e->default_value : e->parameter_value;
  if (v.empty()) return std::nullopt;
  return parse_integer(v, node_id);
}

std::string DeviceDescription::string_value(std::uint16_t index, std::uint8_t sub) const {
  const Entry* e = find(index, sub);
  if (e == nullptr) return {};
  return e->parameter_value.empty() ? e->default_value : e->parameter_value;
}

namespace {
std::optional<std::uint32_t> identity(const DeviceDescription& d, std::uint8_t sub, const std::optional<std::uint32_t>& info) {
  if (const auto v = d.value(0x1018, sub)) {
    if (*v != 0 || !info) return static_cast<std::uint32_t>(*v);
  }
  return info;
}
}  // namespace

std::optional<std::uint32_t> DeviceDescription::vendor_id() const { return identity(*this, 1, device.vendor_number); }
std::optional<std::uint32_t> DeviceDescription::product_code() const { return identity(*this, 2, device.product_number); }
std::optional<std::uint32_t> DeviceDescription::revision() const { return identity(*this, 3, device.revision_number); }

int DeviceDescription::rpdo_count() const noexcept {
  if (device.nr_rx_pdo >= 0) return device.nr_rx_pdo;
  int n = 0;
  while (n < 512 && object(static_cast<std::uint16_t>(0x1600 + n)) != nullptr) ++n;
  return n;
}

int DeviceDescription::tpdo_count() const noexcept {
  if (device.nr_tx_pdo >= 0) return device.nr_tx_pdo;
  int n = 0;
  while (n < 512 && object(static_cast<std::uint16_t>(0x1A00 + n)) != nullptr) ++n;
  return n;
}

std::string DeviceDescription::where(const Entry& e) const {
  const Object* o = object(e.index);
  const bool var = o != nullptr && o->type != ObjectType::kArray && o->type != ObjectType::kRecord;
  char sec[16];
  if (var) {
    std::snprintf(sec, sizeof(sec), "[%04X]", e.index);
  } else {
    std::snprintf(sec, sizeof(sec), "[%04Xsub%X]", e.index, e.sub);
  }
  return source + ":" + std::to_string(e.line) + " " + sec;
}

namespace {
std::shared_ptr<const DeviceDescription> parse_builtin(const char* text, const char* name) {
  return std::make_shared<const DeviceDescription>(parse(text, name));
}
}  // namespace

std::shared_ptr<const DeviceDescription> generic_drive() {
  static const std::shared_ptr<const DeviceDescription> d = parse_builtin(generic_drive_text(), "config/hal/eds/comand_cia402_drive.eds");
  return d;
}

std::shared_ptr<const DeviceDescription> generic_imu() {
  static const std::shared_ptr<const DeviceDescription> d = parse_builtin(generic_imu_text(), "config/hal/eds/comand_imu.eds");
  return d;
}

}  // namespace comand::hal::eds
