#include "hal/protocol.hpp"

namespace comand::hal::protocol {

using canopen::PdoEntry;
using canopen::PdoMapping;

namespace {
PdoMapping mapping(std::initializer_list<PdoEntry> e) noexcept {
  PdoMapping m;
  for (const PdoEntry& x : e) m.entries[m.count++] = x;
  return m;
}
}  // namespace

PdoSet drive_pdos(bool fd, std::int8_t mode, bool torque_offset) noexcept {
  PdoSet s;
  const PdoEntry sw{cia402::kStatusword, 0, 16};
  const PdoEntry pos{cia402::kPositionActual, 0, 32};
  const PdoEntry vel{cia402::kVelocityActual, 0, 32};
  const PdoEntry tq{cia402::kTorqueActual, 0, 16};
  if (fd) {
    s.tpdo[0] = mapping({sw, pos, vel, tq});
    s.tpdo_count = 1;
  } else {
    s.tpdo[0] = mapping({sw, pos});
    s.tpdo[1] = mapping({vel, tq});
    s.tpdo_count = 2;
  }
  const PdoEntry target = mode == cia402::kModeCyclicSyncPosition   ? PdoEntry{cia402::kTargetPosition, 0, 32}
                          : mode == cia402::kModeCyclicSyncVelocity ? PdoEntry{cia402::kTargetVelocity, 0, 32}
                                                                    : PdoEntry{cia402::kTargetTorque, 0, 16};
  s.rpdo = mapping({{cia402::kControlword, 0, 16}, target});
  if (torque_offset && mode != cia402::kModeCyclicSyncTorque) s.rpdo.entries[s.rpdo.count++] = PdoEntry{cia402::kTorqueOffset, 0, 16};
  s.rpdo_count = 1;
  return s;
}

PdoSet imu_pdos(bool fd) noexcept {
  PdoSet s;
  const PdoEntry q[] = {{kImuOrientation, 1, 16}, {kImuOrientation, 2, 16}, {kImuOrientation, 3, 16},
                        {kImuOrientation, 4, 16}};
  const PdoEntry w[] = {{kImuAngularVelocity, 1, 16}, {kImuAngularVelocity, 2, 16},
                        {kImuAngularVelocity, 3, 16}};
  const PdoEntry a[] = {{kImuAcceleration, 1, 16}, {kImuAcceleration, 2, 16},
                        {kImuAcceleration, 3, 16}};
  if (fd) {
    PdoMapping m;
    for (const PdoEntry& e : q) m.entries[m.count++] = e;
    for (const PdoEntry& e : w) m.entries[m.count++] = e;
    for (const PdoEntry& e : a) m.entries[m.count++] = e;
    s.tpdo[0] = m;
    s.tpdo_count = 1;
    return s;
  }
  s.tpdo[0] = mapping({q[0], q[1], q[2], q[3]});
  s.tpdo[1] = mapping({w[0], w[1], w[2]});
  s.tpdo[2] = mapping({a[0], a[1], a[2]});
  s.tpdo_count = 3;
  return s;
}

}  // namespace comand::hal::protocol
