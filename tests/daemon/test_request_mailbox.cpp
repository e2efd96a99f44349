// The request mailbox between request threads and the RT thread (daemon/request_mailbox.hpp):
// the gains slot is never written while the RT side copies it, events are taken once, a velocity
// command is never torn, and a writer racing the RT side never hands it a mixed configuration.
#include "daemon/request_mailbox.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <thread>

namespace comand::daemon {
namespace {

TEST(RequestMailbox, GainsSlotIsOwnedByOneSideAtATime) {
  RequestMailbox m;
  EXPECT_EQ(m.params_claim(), nullptr);  // nothing posted
  control::ControllerConfig a;
  a.wbc.w_sigma = 111.0;
  const std::uint64_t s1 = m.try_post_params(a);
  EXPECT_EQ(s1, 1u);
  const control::ControllerConfig* p = m.params_claim();
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(p->wbc.w_sigma, 111.0);
  // While the RT side copies, a request thread cannot overwrite the slot.
  control::ControllerConfig b;
  b.wbc.w_sigma = 222.0;
  EXPECT_EQ(m.try_post_params(b), 0u);
  EXPECT_EQ(p->wbc.w_sigma, 111.0);
  EXPECT_EQ(m.params_applied(), 0u);
  m.params_done();
  EXPECT_EQ(m.params_applied(), s1);
  EXPECT_EQ(m.params_claim(), nullptr);  // taken once
  // Posted again: replaces a configuration not taken yet.
  EXPECT_EQ(m.try_post_params(b), 2u);
  control::ControllerConfig c;
  c.wbc.w_sigma = 333.0;
  EXPECT_EQ(m.try_post_params(c), 3u);
  p = m.params_claim();
  ASSERT_NE(p, nullptr);
  EXPECT_EQ(p->wbc.w_sigma, 333.0);
  m.params_done();
  EXPECT_EQ(m.params_applied(), 3u);
}

TEST(RequestMailbox, EventsAreTakenOnceAndEstopNeedsNoLock) {
  RequestMailbox m;
  RequestMailbox::Taken t = m.take();
  EXPECT_FALSE(t.estop || t.reset || t.walk || t.stop);
  m.post_walk({0.2, 0.0, 0.1});
  m.post_estop();
  t = m.take();
  EXPECT_TRUE(t.walk);
  EXPECT_TRUE(t.estop);
  EXPECT_EQ(t.command.vx_mps, 0.2);
  EXPECT_EQ(t.command.wz_radps, 0.1);
  t = m.take();
  EXPECT_FALSE(t.walk || t.estop);
  EXPECT_TRUE(m.estop_pending(0));
}

// A writer hammering the slot with configurations whose fields all carry the same value, the RT
// side claiming and checking them: never a mix of two configurations.
TEST(RequestMailbox, ConcurrentPostsNeverHandTheRtSideAMixedConfiguration) {
  RequestMailbox m;
  std::atomic<bool> stop{false};
  std::thread writer([&] {
    double v = 1.0;
    while (!stop.load()) {
      control::ControllerConfig c;
      c.wbc.w_sigma = v;
      c.gait.swing_clearance_m = v;
      c.com_height_offset_m = v;
      while (m.try_post_params(c) == 0 && !stop.load()) std::this_thread::yield();
      v += 1.0;
    }
  });
  int claimed = 0, mixed = 0;
  while (claimed < 200) {  // the writer posts without end: this terminates
    if (const control::ControllerConfig* p = m.params_claim()) {
      ++claimed;
      if (p->wbc.w_sigma != p->gait.swing_clearance_m || p->wbc.w_sigma != p->com_height_offset_m) ++mixed;
      m.params_done();
    } else {
      std::this_thread::yield();
    }
  }
  stop.store(true);
  writer.join();
  EXPECT_GT(claimed, 0);
  EXPECT_EQ(mixed, 0);
}

}  // namespace
}  // namespace comand::daemon
