// The demo scenario over real SocketCAN (vcan0, or $AUTOSHAPER_VCAN_IFACE): host and virtual
// axes on two sockets of one interface, in lockstep simulated time (so it is short even under
// the VM's software emulation). With the real plugin it also checks the tuning; with the
// pass-through test double it checks the bus path alone. Run through tests/vcan/run-in-vm.
#include <cstdlib>
#include <string>

#include <gtest/gtest.h>

#include "autoshaper/host/demo.hpp"

namespace autoshaper::host {
namespace {

std::string iface() {
  const char* n = std::getenv("AUTOSHAPER_VCAN_IFACE");
  return n && *n ? n : "vcan0";
}

TEST(DemoOverVcan, BringsUpRunsTheMovesAndReportsEachOne) {
  DemoOptions o;
  o.iface = iface();
  o.moves = 6;
  o.payload_change_move = 4;
#ifdef AUTOSHAPER_REAL_PLUGIN
  o.plugin_path = AUTOSHAPER_REAL_PLUGIN;
#else
  o.plugin_path = FAKE_PLUGIN_PASSTHROUGH;
#endif
  o.worker_wait_s = 10.0;  // the VM is slow
  const DemoResult r = run_demo(o);
  EXPECT_EQ(r.bus, iface());
  ASSERT_EQ(r.moves.size(), 12u);
  for (const DemoMove& m : r.moves) EXPECT_GT(m.unshaped_residual_rms_units, 0.005);
  EXPECT_NEAR(r.moves[3].true_frequency_hz, 2.8, 1e-9);
  EXPECT_GT(r.moves[3].fixed_zvd_residual_vibration_percent, 12.0);
#ifdef AUTOSHAPER_REAL_PLUGIN
  for (int axis = 0; axis < 2; ++axis) {
    EXPECT_LE(r.moves[static_cast<std::size_t>(axis * 6 + 2)].residual_vibration_percent, 5.0)
        << "axis " << axis + 1 << " move 3";
  }
  EXPECT_LE(r.moves[5].residual_vibration_percent, 5.0) << "axis 1 move 6, after the change";
#else
  for (const DemoMove& m : r.moves) EXPECT_NEAR(m.residual_vibration_percent, 100.0, 3.0);
#endif
  for (std::size_t i = 0; i < r.max_shaped_step_counts.size(); ++i)
    EXPECT_LE(r.max_shaped_step_counts[i], r.max_target_step_counts[i] + 1.0);
}

}  // namespace
}  // namespace autoshaper::host
