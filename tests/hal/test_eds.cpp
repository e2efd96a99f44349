// CiA 306 EDS/DCF parser: the shipped generic descriptions, a fictional commercial-style drive EDS
// and its DCF, integer expressions, and every error naming file, line and section.
#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "hal/eds.hpp"

namespace eds = comand::hal::eds;

namespace {

std::string error_of(const std::string& text, const std::string& source = "t.eds") {
  try {
    (void)eds::parse(text, source);
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

const char* kMinimal = R"([DeviceInfo]
VendorName=x
VendorNumber=0x10
ProductNumber=0x20
RevisionNumber=0x30

[MandatoryObjects]
SupportedObjects=1
1=0x1000

[1000]
ParameterName=Device type
ObjectType=0x7
DataType=0x0007
AccessType=ro
DefaultValue=0x00020192
PDOMapping=0
)";

}  // namespace

TEST(EdsInteger, Forms) {
  EXPECT_EQ(eds::parse_integer("42"), 42U);
  EXPECT_EQ(eds::parse_integer("0x2A"), 42U);
  EXPECT_EQ(eds::parse_integer("052"), 42U);  // octal, CiA 306
  EXPECT_EQ(eds::parse_integer("0"), 0U);
  EXPECT_EQ(eds::parse_integer("$NODEID+0x180", 5), 0x185U);
  EXPECT_EQ(eds::parse_integer("0x180 + $nodeid", 5), 0x185U);
  EXPECT_EQ(eds::parse_integer("$NODEID+0x80000200", 3), 0x80000203U);
  EXPECT_EQ(eds::parse_integer("-1"), ~std::uint64_t{0});
  EXPECT_FALSE(eds::parse_integer(""));
  EXPECT_FALSE(eds::parse_integer("0x"));
  EXPECT_FALSE(eds::parse_integer("12a"));
  EXPECT_FALSE(eds::parse_integer("09"));
  EXPECT_FALSE(eds::parse_integer("1+"));
  EXPECT_FALSE(eds::parse_integer("0x10000000000000000"));
}

TEST(Eds, GenericDriveIsACia402ServoWithTheProfilePdos) {
  const auto d = eds::generic_drive();
  EXPECT_EQ(d->value(0x1000, 0), 0x00020192U);
  EXPECT_EQ(*d->value(0x1000, 0) & 0xFFFF, 402U);
  EXPECT_EQ(d->vendor_id(), 0x00C0FFEEU);
  EXPECT_EQ(d->product_code(), 0x00000402U);
  EXPECT_EQ(d->revision(), 0x00010000U);
  EXPECT_EQ(d->rpdo_count(), 1);
  EXPECT_EQ(d->tpdo_count(), 3);
  EXPECT_FALSE(d->dcf);
  for (std::uint16_t idx : {0x6041, 0x6064, 0x606C, 0x6077}) {
    const eds::Entry* e = d->find(idx, 0);
    ASSERT_NE(e, nullptr) << std::hex << idx;
    EXPECT_TRUE(e->pdo_mapping);
    EXPECT_TRUE(e->readable());
    EXPECT_FALSE(e->writable());
  }
  ASSERT_NE(d->find(0x6071, 0), nullptr);
  EXPECT_TRUE(d->find(0x6071, 0)->writable());
  EXPECT_EQ(d->find(0x6071, 0)->bits(), 16U);
  EXPECT_EQ(d->value(0x1800, 1, 7), 0x80000187U);  // $NODEID+0x80000180
  EXPECT_EQ(d->value(0x1A00, 0), 2U);              // default TPDO1: statusword, position
  EXPECT_EQ(d->value(0x1A00, 2), 0x60640020U);
  EXPECT_EQ(d->string_value(0x1008, 0), "comand generic CiA 402 servo drive");
  EXPECT_EQ(d->value(0x6502, 0), 0x3A0U);  // cyclic synchronous torque, velocity, position; homing
  EXPECT_TRUE(d->find(0x607A, 0)->pdo_mapping);  // target position (CSP)
  EXPECT_TRUE(d->find(0x60FF, 0)->pdo_mapping);  // target velocity (CSV)
  EXPECT_EQ(d->value(0x2300, 1), 100000U);        // the emulation's CSP stiffness
  EXPECT_NE(d->where(*d->find(0x1018, 2)).find("[1018sub2]"), std::string::npos);
}

TEST(Eds, GenericImu) {
  const auto d = eds::generic_imu();
  EXPECT_EQ(d->value(0x1000, 0), 0U);
  EXPECT_EQ(d->rpdo_count(), 0);
  EXPECT_EQ(d->tpdo_count(), 3);
  ASSERT_NE(d->find(0x2100, 4), nullptr);
  EXPECT_TRUE(d->find(0x2100, 4)->pdo_mapping);
  EXPECT_EQ(d->find(0x2100, 4)->data_type, eds::type::kInteger16);
  EXPECT_EQ(d->find(0x2101, 4), nullptr);
}

TEST(Eds, CommercialStyleEdsAndDcf) {
  const auto e = eds::load("tests/data/eds/acme_sv2.eds");
  EXPECT_EQ(e.device.vendor_name, "ACME Motion GmbH (fictional)");
  EXPECT_EQ(e.vendor_id(), 0x4A3U);
  EXPECT_EQ(e.rpdo_count(), 4);
  EXPECT_EQ(e.tpdo_count(), 4);
  EXPECT_EQ(e.device.baud_rates_kbit.size(), 8U);
  EXPECT_TRUE(e.device.lss_supported);
  // CompactSubObj=8: sub 0 (count) and subs 1..8 generated from the object's own keys.
  const eds::Object* errors = e.object(0x1003);
  ASSERT_NE(errors, nullptr);
  EXPECT_EQ(errors->type, eds::ObjectType::kArray);
  EXPECT_EQ(errors->subs.size(), 9U);
  EXPECT_EQ(e.value(0x1003, 0), 8U);
  EXPECT_EQ(e.find(0x1003, 8)->data_type, eds::type::kUnsigned32);
  EXPECT_EQ(e.find(0x6040, 0)->access, eds::Access::kRww);
  EXPECT_EQ(e.value(0x1017, 0), 0U);
  EXPECT_EQ(e.string_value(0x1008, 0), "ACME SV2-48/20 servo amplifier, CANopen CiA 402");

  const auto d = eds::load("tests/data/eds/acme_sv2_node5.dcf");
  EXPECT_TRUE(d.dcf);
  EXPECT_EQ(d.commissioning.node_id, 5);
  EXPECT_EQ(d.commissioning.node_name, "RKneeSag");
  EXPECT_EQ(d.commissioning.baudrate_kbit, 1000);
  EXPECT_EQ(d.value(0x1017, 0), 100U);  // ParameterValue wins over DefaultValue
  EXPECT_EQ(d.value(0x1018, 4), 0x12345U);
}

TEST(Eds, MinimalFileParses) {
  const auto d = eds::parse(kMinimal, "m.eds");
  EXPECT_EQ(d.vendor_id(), 0x10U);  // no 0x1018: from [DeviceInfo]
  EXPECT_EQ(d.product_code(), 0x20U);
  EXPECT_EQ(d.revision(), 0x30U);
  EXPECT_EQ(d.objects.size(), 1U);
  EXPECT_EQ(d.rpdo_count(), 0);
  // Comments, blank lines, CRLF, a byte order mark and lower-case keys are accepted.
  std::string crlf = "\xEF\xBB\xBF; comment\r\n";
  for (char c : std::string(kMinimal)) {
    if (c == '\n') crlf += "\r\n"; else crlf += c;
  }
  EXPECT_EQ(eds::parse(crlf, "crlf.eds").value(0x1000, 0), 0x00020192U);
}

TEST(Eds, ErrorsNameFileLineAndSection) {
  std::string t = kMinimal;
  EXPECT_EQ(error_of("x=1\n[DeviceInfo]\n"), "t.eds:1: 'x=1' before the first [section]");
  EXPECT_EQ(error_of("[DeviceInfo]\nnonsense\n"), "t.eds:2: [DeviceInfo] expected 'key=value' or '[section]', found 'nonsense'");
  EXPECT_EQ(error_of("[DeviceInfo\n"), "t.eds:1: malformed section header '[DeviceInfo': expected [name]");
  EXPECT_EQ(error_of("[FileInfo]\n"), "t.eds:1: no [DeviceInfo] section: not a CiA 306 EDS/DCF");
  EXPECT_EQ(error_of(t + "[deviceinfo]\n"), "t.eds:18: section [deviceinfo] appears twice (first at line 1)");
  EXPECT_EQ(error_of("[DeviceInfo]\nVendorName=a\nvendorname=b\n"),
            "t.eds:3: [DeviceInfo] key 'vendorname' appears twice (first at line 2)");
  EXPECT_EQ(error_of("[DeviceInfo]\nVendorNumber=ACME\n"),
            "t.eds:2: [DeviceInfo] key 'VendorNumber' = 'ACME': expected an UNSIGNED32");

  std::string bad_access = t;
  bad_access.replace(bad_access.find("AccessType=ro"), 13, "AccessType=read");
  EXPECT_EQ(error_of(bad_access), "t.eds:15: [1000] key 'AccessType' = 'read': expected ro, wo, rw, rwr, rww or const");
  std::string no_type = t;
  no_type.replace(no_type.find("DataType=0x0007\n"), 16, "");
  EXPECT_EQ(error_of(no_type), "t.eds:11: [1000] key 'DataType' is missing: expected a CiA 301 data type index such as 0x0007");
  std::string bad_default = t;
  bad_default.replace(bad_default.find("0x00020192"), 10, "servo");
  EXPECT_EQ(error_of(bad_default),
            "t.eds:16: [1000] key 'DefaultValue' = 'servo': expected an integer for UNSIGNED32 (decimal, 0x hex, or $NODEID+n)");
  std::string bad_pdo = t;
  bad_pdo.replace(bad_pdo.find("PDOMapping=0"), 12, "PDOMapping=2");
  EXPECT_EQ(error_of(bad_pdo), "t.eds:17: [1000] key 'PDOMapping' = '2': expected 0 or 1");

  std::string listed = t;
  listed.replace(listed.find("SupportedObjects=1\n1=0x1000"), 27, "SupportedObjects=2\n1=0x1000\n2=0x1018");
  EXPECT_EQ(error_of(listed), "t.eds:10: [MandatoryObjects] 2=0x1018 lists object 0x1018 but there is no section [1018]");
  std::string short_list = t;
  short_list.replace(short_list.find("SupportedObjects=1"), 18, "SupportedObjects=2");
  EXPECT_EQ(error_of(short_list), "t.eds:7: [MandatoryObjects] SupportedObjects=2 but key '2' is missing");

  const std::string record = t + R"(
[1018]
ParameterName=Identity object
ObjectType=0x9
SubNumber=2

[1018sub0]
ParameterName=Highest sub-index supported
ObjectType=0x7
DataType=0x0005
AccessType=const
DefaultValue=1
PDOMapping=0
)";
  EXPECT_EQ(error_of(record), "t.eds:22: [1018] SubNumber=2 but 1 [1018subN] sections found");
  EXPECT_EQ(error_of(t + "\n[2000sub1]\nParameterName=x\nDataType=7\nAccessType=ro\n"),
            "t.eds:19: [2000sub1] sub-index section without its object section [2000]");
  EXPECT_EQ(error_of(t + "\n[2000]\nParameterName=x\nObjectType=0x3\n"),
            "t.eds:21: [2000] key 'ObjectType' = '0x3': expected 0x7 (VAR), 0x8 (ARRAY), 0x9 (RECORD), 0x2 (DOMAIN), 0x5 or 0x6");
  EXPECT_EQ(error_of(t + "\n[2000]\nObjectType=0x7\n"),
            "t.eds:19: [2000] key 'ParameterName' is missing: expected the object's name");
  EXPECT_NE(error_of("", "missing.eds").find("missing.eds:1:"), std::string::npos);
  try {
    (void)eds::load("tests/data/eds/does_not_exist.eds");
    FAIL();
  } catch (const std::runtime_error& e) {
    EXPECT_STREQ(e.what(), "tests/data/eds/does_not_exist.eds: cannot open EDS/DCF file");
  }
}

TEST(Eds, SectionWithSubNumberButNoObjectTypeIsARecord) {
  const std::string t = std::string(kMinimal) + R"(
[2026]
ParameterName=Temperature object
SubNumber=2

[2026sub0]
ParameterName=Highest sub-index supported
ObjectType=0x7
DataType=0x0005
AccessType=ro
DefaultValue=1
PDOMapping=0

[2026sub1]
ParameterName=Motor temperature
ObjectType=0x7
DataType=0x0003
AccessType=ro
PDOMapping=1
)";
  const auto d = eds::parse(t, "vendor.eds");
  ASSERT_NE(d.object(0x2026), nullptr);
  EXPECT_EQ(d.object(0x2026)->type, eds::ObjectType::kRecord);
  EXPECT_TRUE(d.find(0x2026, 1)->pdo_mapping);
  EXPECT_FALSE(d.value(0x2026, 1));  // no DefaultValue
}
