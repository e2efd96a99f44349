#pragma once
// CANopen device descriptions (CiA 306): EDS and DCF files, INI syntax. parse() reads the file
// info, device info (identity, baud rates, PDO counts), commissioning data of a DCF and the object
// dictionary (VAR, ARRAY, RECORD objects and their sub-objects, DefaultValue / ParameterValue,
// $NODEID expressions, CompactSubObj). Configuration time only: throws std::runtime_error naming
// the file, line, section, key and what was expected.

#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace comand::hal::eds {

enum class ObjectType : std::uint8_t { kNull = 0, kDomain = 2, kDefType = 5, kDefStruct = 6, kVar = 7, kArray = 8, kRecord = 9 };
enum class Access : std::uint8_t { kRo, kWo, kRw, kRwr, kRww, kConst };

// CiA 301 data types (table 44), the ones the HAL and the tools name.
namespace type {
inline constexpr std::uint16_t kBoolean = 0x0001;
inline constexpr std::uint16_t kInteger8 = 0x0002;
inline constexpr std::uint16_t kInteger16 = 0x0003;
inline constexpr std::uint16_t kInteger32 = 0x0004;
inline constexpr std::uint16_t kUnsigned8 = 0x0005;
inline constexpr std::uint16_t kUnsigned16 = 0x0006;
inline constexpr std::uint16_t kUnsigned32 = 0x0007;
inline constexpr std::uint16_t kReal32 = 0x0008;
inline constexpr std::uint16_t kVisibleString = 0x0009;
inline constexpr std::uint16_t kOctetString = 0x000A;
inline constexpr std::uint16_t kUnicodeString = 0x000B;
inline constexpr std::uint16_t kDomain = 0x000F;
inline constexpr std::uint16_t kReal64 = 0x0011;
inline constexpr std::uint16_t kInteger64 = 0x0015;
inline constexpr std::uint16_t kUnsigned64 = 0x001B;
}  // namespace type
[[nodiscard]] const char* data_type_name(std::uint16_t t) noexcept;
// Size in bits of a fixed-size basic type, 0 for strings, domains and unknown types.
[[nodiscard]] unsigned data_type_bits(std::uint16_t t) noexcept;
[[nodiscard]] const char* to_string(Access a) noexcept;

// One sub-object (a VAR object is its own sub-index 0).
struct Entry {
  std::uint16_t index = 0;
  std::uint8_t sub = 0;
  std::string name;
  std::uint16_t data_type = 0;
  Access access = Access::kRo;
  std::string default_value;    // as written (may contain $NODEID)
  std::string parameter_value;  // DCF only; empty if absent
  std::string low_limit, high_limit;
  bool pdo_mapping = false;
  int line = 0;  // line of its section header
  [[nodiscard]] bool readable() const noexcept { return access != Access::kWo; }
  [[nodiscard]] bool writable() const noexcept {
    return access == Access::kWo || access == Access::kRw || access == Access::kRwr || access == Access::kRww;
  }
  [[nodiscard]] unsigned bits() const noexcept { return data_type_bits(data_type); }
  [[nodiscard]] bool is_string() const noexcept {
    return data_type == type::kVisibleString || data_type == type::kOctetString || data_type == type::kUnicodeString;
  }
};

struct Object {
  std::uint16_t index = 0;
  std::string name;
  ObjectType type = ObjectType::kVar;
  std::map<std::uint8_t, Entry> subs;  // VAR: {0: itself}
  int line = 0;
};

struct DeviceInfo {
  std::string vendor_name, product_name, order_code;
  std::optional<std::uint32_t> vendor_number, product_number, revision_number;
  std::vector<int> baud_rates_kbit;  // BaudRate_<k>=1
  int granularity = 8;
  int nr_rx_pdo = -1, nr_tx_pdo = -1;  // -1: not given
  bool lss_supported = false;
};

struct Commissioning {  // [DeviceComissioning] of a DCF (CiA 306 spells it with one m)
  int node_id = 0;      // 0: not given
  std::string node_name;
  int baudrate_kbit = 0;
};

struct DeviceDescription {
  std::string source;  // file name for messages
  bool dcf = false;    // a [DeviceComissioning] section or any ParameterValue was present
  std::string file_description, created_by, eds_version;
  DeviceInfo device;
  Commissioning commissioning;
  std::map<std::uint16_t, Object> objects;

  [[nodiscard]] const Object* object(std::uint16_t index) const noexcept;
  [[nodiscard]] const Entry* find(std::uint16_t index, std::uint8_t sub) const noexcept;
  // Integer value of an entry: ParameterValue (DCF) if present, else DefaultValue, with $NODEID
  // replaced by node_id. nullopt if the entry is missing, has no value or is not a number.
  [[nodiscard]] std::optional<std::uint64_t> value(std::uint16_t index, std::uint8_t sub, int node_id = 0) const;
  // The string value (VISIBLE_STRING entries), empty if missing.
  [[nodiscard]] std::string string_value(std::uint16_t index, std::uint8_t sub) const;
  // Identity: 0x1018 values if present, else [DeviceInfo] numbers.
  [[nodiscard]] std::optional<std::uint32_t> vendor_id() const;
  [[nodiscard]] std::optional<std::uint32_t> product_code() const;
  [[nodiscard]] std::optional<std::uint32_t> revision() const;
  // Number of RPDOs / TPDOs: NrOfRXPDO/NrOfTXPDO if given, else the mapping objects present.
  [[nodiscard]] int rpdo_count() const noexcept;
  [[nodiscard]] int tpdo_count() const noexcept;
  // "file:line [section]" for an entry.
  [[nodiscard]] std::string where(const Entry& e) const;
};

[[nodiscard]] DeviceDescription parse(const std::string& text, const std::string& source);
[[nodiscard]] DeviceDescription load(const std::filesystem::path& file);
// Evaluate an integer expression of CiA 306 (decimal, 0x hex, leading-0 octal, "$NODEID+...").
// Returns nullopt if it is not one.
[[nodiscard]] std::optional<std::uint64_t> parse_integer(const std::string& s, int node_id = 0);

// The project's generic descriptions (config/hal/eds/*.eds, compiled into the library).
[[nodiscard]] std::shared_ptr<const DeviceDescription> generic_drive();
[[nodiscard]] std::shared_ptr<const DeviceDescription> generic_imu();
[[nodiscard]] const char* generic_drive_text() noexcept;
[[nodiscard]] const char* generic_imu_text() noexcept;

}  // namespace comand::hal::eds
