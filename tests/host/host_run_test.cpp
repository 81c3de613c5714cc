// A whole host run in process (host, pass-through plugin, two virtual axes, lockstep on the
// in-process bus): the orderly end, a drive fault, and a failure injected at each stage. Issue
// 15 row 1: after any of them every drive is disabled and its node stopped.
#include "autoshaper/host/host_run.hpp"

#include <chrono>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

#include <fmt/format.h>
#include <gtest/gtest.h>

#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/host/config.hpp"
#include "autoshaper/host/host_cycle.hpp"
#include "autoshaper/host/lockstep_channel.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/virtual_axis.hpp"

namespace autoshaper::host {
namespace {

using namespace std::chrono_literals;
using can_io::Cia402State;

struct RunBench : InProcessLockstep {
  static constexpr const char* kTwoAxes =
      R"({"axes":[{"node_id":1,"counts_per_unit":1000},{"node_id":2,"counts_per_unit":1000}]})";
  HostConfig config;
  PluginLibrary lib{FAKE_PLUGIN_PASSTHROUGH};
  PluginInstance plugin{lib, config.plugin_config_json};
  explicit RunBench(const can_io::Cia402DriveOptions& variant = {}, const std::string& json = kTwoAxes)
      : config(parse_host_config(json)), variant_(variant) {
    plugin.activate(0.001);
    drives.power_on(now);
  }
  can_io::Cia402DriveOptions variant_;
  VirtualAxis a1{axis(1, variant_)}, a2{axis(2, variant_)};
  VirtualAxisRunner drives{drive_ch, {&a1, &a2}};
  HostCycle host{config, host_ch, &plugin};
  std::chrono::nanoseconds now{0};
  std::function<void()> during_turn;  // e.g. a drive fault at some time

  static VirtualAxisOptions axis(std::uint8_t node, const can_io::Cia402DriveOptions& variant) {
    VirtualAxisOptions o;
    o.drive = variant;
    o.node = node;
    o.plant.modes = {sim::ModeSpec{4.0, 0.02, 1.0}};
    o.encoder.counts_per_unit = 1000;
    return o;
  }
  // The pacing: the drives take their turn, then time moves one period.
  std::chrono::nanoseconds turn() {
    std::error_code ec;
    host_ch.send_marker(ec);
    if (!drive_ch.wait_for_peer(1000ms, ec)) throw std::runtime_error("drives: no marker");
    drives.poll(now);
    if (during_turn) during_turn();
    drive_ch.send_marker(ec);
    if (!host_ch.wait_for_peer(1000ms, ec)) throw std::runtime_error("host: no marker");
    now += 1ms;
    clock->set(now);
    return now;
  }
  RunOutcome run(const std::optional<MoveProgram>& program, RunSettings settings = {}) {
    return run_host(host, host_ch, program, [this] { return turn(); }, settings);
  }
  // Lets the drives see the last frames (the NMT commands after the stop).
  void settle() {
    for (int k = 0; k < 3; ++k) turn();
  }
};

MoveProgram short_program() {
  return parse_program(R"({"start_delay_s":0.05,"axes":[
      {"node_id":1,"moves":[{"to":5,"velocity":100,"acceleration":2000,"dwell_s":0.1}]},
      {"node_id":2,"moves":[{"to":-5,"velocity":100,"acceleration":2000,"dwell_s":0.1}]}]})");
}

bool power_stage_off(Cia402State s) {
  return s == Cia402State::switch_on_disabled || s == Cia402State::ready_to_switch_on ||
         s == Cia402State::fault;
}

TEST(HostRun, EndsAProgramWithDisableOperationAndShutdownThenStopsTheNodes) {
  RunBench b;
  const RunOutcome r = b.run(short_program());
  b.settle();
  EXPECT_FALSE(r.bring_up_failed);
  EXPECT_FALSE(r.fault);
  EXPECT_TRUE(r.stop.done);
  EXPECT_EQ(r.stop.kind, StopKind::orderly);
  EXPECT_TRUE(r.stop.all_off);
  EXPECT_TRUE(r.stop.incomplete_nodes.empty());
  for (VirtualAxis* a : {&b.a1, &b.a2}) {
    EXPECT_EQ(a->drive().state(), Cia402State::ready_to_switch_on) << int(a->drive().node());
    EXPECT_EQ(a->drive().nmt_state(), can_io::NmtState::stopped);
  }
  EXPECT_DOUBLE_EQ(b.host.axis(0).target_counts, 5000);
  EXPECT_DOUBLE_EQ(b.host.axis(1).target_counts, -5000);
}

TEST(HostRun, ADriveFaultQuickStopsAndDisablesEveryAxis) {
  RunBench b;
  bool raised = false;
  b.during_turn = [&] {
    if (!raised && b.host.program_time_s() > 0.06) {
      raised = true;
      b.a2.drive().raise_fault(0x2310, b.now, b.drives.sink());
    }
  };
  const RunOutcome r = b.run(short_program());
  b.settle();
  EXPECT_TRUE(r.fault);
  EXPECT_TRUE(r.fault_stopped[1]);
  EXPECT_EQ(r.stop.kind, StopKind::fault);
  EXPECT_TRUE(r.stop.all_off);
  EXPECT_EQ(b.a1.drive().state(), Cia402State::switch_on_disabled);  // 0x02, then 0x00
  EXPECT_EQ(b.a2.drive().state(), Cia402State::fault);
  for (VirtualAxis* a : {&b.a1, &b.a2}) EXPECT_EQ(a->drive().nmt_state(), can_io::NmtState::stopped);
}

// Issue 12 item 5: drives that are not the host's own; each brings up and completes the
// program (the host maps the PDOs by SDO after reset communication, skips what is optional).
struct Variant {
  const char* name;
  void (*tweak)(can_io::Cia402DriveOptions&);
};
class HostRunDrive : public ::testing::TestWithParam<Variant> {};

TEST_P(HostRunDrive, BringsUpTheDriveAndCompletesAProgram) {
  can_io::Cia402DriveOptions d;
  GetParam().tweak(d);
  RunBench b(d);
  std::vector<std::string> warnings;
  RunSettings s;
  s.after_cycle = [&] {
    can_io::Cia402Event e;
    while (b.host.master().pop_event(e))
      if (e.kind == can_io::Cia402EventKind::configuration_skipped) warnings.push_back(describe(e));
  };
  const RunOutcome r = b.run(short_program(), s);
  b.settle();
  ASSERT_FALSE(r.bring_up_failed) << (r.bring_up_errors.empty() ? "" : r.bring_up_errors[0]);
  EXPECT_FALSE(r.fault);
  EXPECT_TRUE(r.stop.all_off);
  EXPECT_DOUBLE_EQ(b.host.axis(0).target_counts, 5000);
  EXPECT_GT(b.host.axis(0).measurements, 100u);
  EXPECT_EQ(b.a1.drive().state(), Cia402State::ready_to_switch_on);
  const std::string name = GetParam().name;
  if (name == "no_60C2" || name == "no_60F4_mapping") {
    EXPECT_FALSE(warnings.empty());
  }
}

INSTANTIATE_TEST_SUITE_P(
    Variants, HostRunDrive,
    ::testing::Values(
        Variant{"cia402_default_mapping", [](can_io::Cia402DriveOptions& d) { d.cia402_default_mapping = true; }},
        Variant{"sdo_150ms", [](can_io::Cia402DriveOptions& d) { d.sdo_latency = 150ms; }},
        Variant{"enable_800ms", [](can_io::Cia402DriveOptions& d) { d.enable_delay = 800ms; }},
        Variant{"no_60C2", [](can_io::Cia402DriveOptions& d) { d.has_interpolation_period = false; }},
        Variant{"no_60F4_mapping", [](can_io::Cia402DriveOptions& d) { d.following_error_mappable = false; }},
        Variant{"all_of_them",
                [](can_io::Cia402DriveOptions& d) {
                  d.cia402_default_mapping = true;
                  d.sdo_latency = 150ms;
                  d.enable_delay = 800ms;
                  d.has_interpolation_period = false;
                  d.following_error_mappable = false;
                }}),
    [](const ::testing::TestParamInfo<Variant>& p) { return std::string(p.param.name); });

// Issue 12 "done when": the host with "eds" completes a program against virtual-axis with
// its shipped EDS, and against a drive whose EDS has no 0x60C2 and no mappable 0x60F4.
TEST(HostRun, CompletesAProgramWithTheShippedEds) {
  const std::string eds = AUTOSHAPER_VIRTUAL_AXIS_EDS;
  RunBench b({}, R"({"axes":[{"node_id":1,"counts_per_unit":1000,"drive":{"eds":")" + eds +
                     R"("}},{"node_id":2,"counts_per_unit":1000,"drive":{"eds":")" + eds + R"("}}]})");
  const RunOutcome r = b.run(short_program());
  ASSERT_FALSE(r.bring_up_failed) << (r.bring_up_errors.empty() ? "" : r.bring_up_errors[0]);
  EXPECT_TRUE(r.stop.all_off);
  EXPECT_DOUBLE_EQ(b.host.axis(1).target_counts, -5000);
  EXPECT_GT(b.host.master().axis(0).tpdo2_received, 0u);
}

// Issue 12 item 1: an explicit "pdo" mapping against the vendor-like drive whose EDS cannot
// map 0x60F4: the velocity goes in TPDO2 instead, on a COB-ID of the user's, and TPDO1 has an
// 8-bit mode display beside the statusword and the position (what the EDS allows).
TEST(HostRun, AnExplicitPdoMappingIsWhatTheDriveGetsAndTheRunCompletes) {
  const std::string eds = AUTOSHAPER_CIA402_DEFAULT_DRIVE_EDS;
  can_io::Cia402DriveOptions d;
  d.cia402_default_mapping = true;
  d.has_interpolation_period = false;
  d.following_error_mappable = false;
  auto axis = [&](int node) {
    return fmt::format(R"({{"node_id":{},"counts_per_unit":1000,"drive":{{"eds":"{}","pdo":{{)"
                       R"("tpdo1":{{"entries":["0x6041/16","0x6064/32","0x6061/8"]}},)"
                       R"("tpdo2":{{"cob_id":{},"entries":["0x606C/32"]}}}}}}}})",
                       node, eds, 0x480 + node);
  };
  RunBench b(d, R"({"axes":[)" + axis(1) + "," + axis(2) + "]}");
  const RunOutcome r = b.run(short_program());
  b.settle();
  ASSERT_FALSE(r.bring_up_failed) << (r.bring_up_errors.empty() ? "" : r.bring_up_errors[0]);
  EXPECT_FALSE(r.fault);
  EXPECT_TRUE(r.stop.all_off);
  const can_io::PdoMapping& m = b.a1.drive().mapping();
  EXPECT_EQ(m.tpdo1.length_bytes(), 7u);
  EXPECT_EQ(m.tpdo1.entries[2], (can_io::PdoEntry{0x6061, 0, 8}));
  EXPECT_TRUE(m.tpdo2.enabled);
  EXPECT_EQ(m.tpdo2.cob_id, 0x481u);
  EXPECT_EQ(m.tpdo2.entries[0], (can_io::PdoEntry{0x606C, 0, 32}));
  EXPECT_EQ(b.a2.drive().mapping().tpdo2.cob_id, 0x482u);
  EXPECT_GT(b.host.master().axis(0).tpdo2_received, 0u);
  EXPECT_EQ(b.host.master().stats().wrong_length_pdos, 0u);
  EXPECT_EQ(b.host.master().stats().unknown_cob_ids, 0u);
  EXPECT_DOUBLE_EQ(b.host.axis(0).target_counts, 5000);
}

TEST(HostRun, WithTheHostsHeartbeatTheDrivesWatchItAndTheRunCompletes) {
  RunBench b({}, R"({"host":{"host_node_id":127},"axes":[{"node_id":1,"counts_per_unit":1000},)"
                 R"({"node_id":2,"counts_per_unit":1000}]})");
  const RunOutcome r = b.run(short_program());
  ASSERT_FALSE(r.bring_up_failed) << (r.bring_up_errors.empty() ? "" : r.bring_up_errors[0]);
  EXPECT_FALSE(r.fault);
  EXPECT_EQ(b.a1.drive().heartbeat_consumer(), 0x7F012Cu);
}

// Issue 15 row 1 / item 2: whatever throws after bring-up started, every drive ends disabled.
class HostRunFailure : public ::testing::TestWithParam<RunStage> {};

TEST_P(HostRunFailure, AnExceptionAtThisStageEndsWithEveryDriveDisabled) {
  RunBench b;
  int calls = 0;
  RunSettings s;
  s.on_stage = [&](RunStage stage) {
    // Mid-way for the stages that repeat: some bring-up steps done, some moves made.
    const int at = stage == RunStage::bring_up ? 5 : stage == RunStage::running ? 60 : 1;
    if (stage == GetParam() && ++calls == at) throw std::runtime_error("injected");
  };
  EXPECT_THROW(b.run(short_program(), s), std::runtime_error);
  b.settle();
  for (VirtualAxis* a : {&b.a1, &b.a2}) {
    EXPECT_TRUE(power_stage_off(a->drive().state()))
        << "node " << int(a->drive().node()) << ": " << to_string(a->drive().state());
    EXPECT_NE(a->drive().state(), Cia402State::operation_enabled);
    EXPECT_EQ(a->drive().nmt_state(), can_io::NmtState::stopped);
  }
  EXPECT_TRUE(b.host.master().all_off());
}

INSTANTIATE_TEST_SUITE_P(EveryStage, HostRunFailure,
                         ::testing::Values(RunStage::bring_up, RunStage::enabled,
                                           RunStage::program_start, RunStage::running,
                                           RunStage::ending));

// Issue 15 row 1: refused before anything is sent to a drive.
TEST(HostRun, RefusesABadProgramBeforeBringUp) {
  RunBench b;
  auto error = [&](const std::string& json) {
    try {
      b.run(parse_program(json));
    } catch (const HostError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_EQ(error(R"({"axes":[{"node_id":9,"moves":[{"to":1}]}]})"),
            "program: axes[0].node_id: node 9 is not in the configuration");
  EXPECT_EQ(error(R"({"axes":[{"node_id":1,"moves":[{"to":1}]},{"node_id":1,"moves":[{"to":2}]}]})"),
            "program: axes[1].node_id: node 1 is listed twice");
  EXPECT_NE(error(R"({"axes":[{"node_id":2,"moves":[{"to":3e6}]}]})")
                .find("program: axes[0].moves[0].to: 3000000 is 3000000000 counts"),
            std::string::npos);
  // Nothing went out: the drives are still in pre-operational, never addressed.
  EXPECT_EQ(b.a1.drive().nmt_state(), can_io::NmtState::pre_operational);
  EXPECT_EQ(b.host.master().axis(0).phase, can_io::AxisPhase::idle);
}

}  // namespace
}  // namespace autoshaper::host
