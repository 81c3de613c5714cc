#include <chrono>
#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "autoshaper/host/config.hpp"
#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/program.hpp"

namespace autoshaper::host {
namespace {

std::string config_error(const std::string& json) {
  try {
    parse_host_config(json);
  } catch (const HostError& e) {
    return e.what();
  }
  return "";
}

std::string program_error(const std::string& json) {
  try {
    parse_program(json);
  } catch (const HostError& e) {
    return e.what();
  }
  return "";
}

TEST(HostConfig, TakesOutTheHostPartAndPassesTheRest) {
  const HostConfig c = parse_host_config(
      R"({"host":{"cycle_period_s":0.002,"heartbeat_ms":50},"axes":[{"node_id":3,"counts_per_unit":100,"mode":"auto"}],"ring_capacity":4096})");
  EXPECT_DOUBLE_EQ(c.cycle_period_s, 0.002);
  EXPECT_EQ(c.heartbeat_ms, 50);
  ASSERT_EQ(c.axes.size(), 1u);
  EXPECT_EQ(c.axes[0].node_id, 3);
  EXPECT_DOUBLE_EQ(c.axes[0].counts_per_unit, 100.0);
  EXPECT_EQ(c.plugin_config_json.find("host"), std::string::npos);
  EXPECT_NE(c.plugin_config_json.find("ring_capacity"), std::string::npos);
}

TEST(HostConfig, TakesEachAxissDriveSettingsOutOfThePluginsPart) {
  const HostConfig c = parse_host_config(
      R"({"host":{"end_nmt":"pre_operational"},"axes":[{"node_id":3,"drive":{"sdo_timeout_s":0.3,"sdo_retries":1,)"
      R"("timeouts_s":{"enable_operation":3.5}}},{"node_id":4}]})");
  ASSERT_EQ(c.axes.size(), 2u);
  ASSERT_TRUE(c.axes[0].sdo.has_value());
  EXPECT_EQ(c.axes[0].sdo->timeout, std::chrono::milliseconds(300));
  EXPECT_EQ(c.axes[0].sdo->retries, 1u);
  ASSERT_TRUE(c.axes[0].timeouts.has_value());
  EXPECT_EQ(c.axes[0].timeouts->enable_operation, std::chrono::milliseconds(3500));
  EXPECT_EQ(c.axes[0].timeouts->boot, can_io::Cia402Timeouts{}.boot);
  EXPECT_FALSE(c.axes[1].sdo.has_value());
  EXPECT_FALSE(c.axes[1].timeouts.has_value());
  EXPECT_EQ(c.end_nmt, EndNmt::pre_operational);
  EXPECT_EQ(c.plugin_config_json.find("drive"), std::string::npos);
}

// Issue 12 item 1: "eds" relative to the configuration file.
TEST(HostConfig, LoadsEachAxissEdsRelativeToTheConfigurationFile) {
  const auto dir = std::filesystem::temp_directory_path() / "autoshaper_config_eds_test";
  std::filesystem::create_directories(dir / "drives");
  std::filesystem::copy_file(AUTOSHAPER_VIRTUAL_AXIS_EDS, dir / "drives" / "va.eds",
                             std::filesystem::copy_options::overwrite_existing);
  {
    std::ofstream(dir / "host.json")
        << R"({"axes":[{"node_id":2,"drive":{"eds":"drives/va.eds","vendor_id":0}}]})";
    std::ofstream(dir / "bad.eds") << "[1000]\nParameterName=Device type\nDataType=0x0007\nAccessType=rx\n";
    std::ofstream(dir / "bad.json") << R"({"axes":[{"node_id":2,"drive":{"eds":"bad.eds"}}]})";
  }
  const HostConfig c = load_host_config((dir / "host.json").string());
  ASSERT_TRUE(c.axes[0].eds.has_value());
  EXPECT_NE(c.axes[0].eds->find(0x1018, 2), nullptr);
  EXPECT_TRUE(c.axes[0].eds->find(0x60F4, 0)->pdo_mappable);
  EXPECT_EQ(c.axes[0].vendor_id, 0u);
  try {
    load_host_config((dir / "bad.json").string());
    ADD_FAILURE() << "a bad EDS was accepted";
  } catch (const HostError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("axes[0].drive.eds: "), std::string::npos) << m;
    EXPECT_NE(m.find("bad.eds:4: [1000] AccessType: 'rx'"), std::string::npos) << m;
  }
  std::filesystem::remove_all(dir);
}

TEST(HostConfig, DefaultTimeoutsSuitRealDrives) {
  const can_io::Cia402Timeouts t;
  std::string error;
  EXPECT_TRUE(t.is_valid(&error)) << error;
  EXPECT_GE(t.enable_operation, std::chrono::seconds(2));
  EXPECT_GE(can_io::SdoClientOptions{}.timeout, std::chrono::milliseconds(200));
}

TEST(HostConfig, BadDriveSettingsAreRefusedNamingTheField) {
  EXPECT_EQ(config_error(R"({"axes":[{"node_id":1,"drive":{"sdo_timeout_s":-1}}]})"),
            "config: axes[0].drive.sdo_timeout_s: must be > 0, got -1");
  EXPECT_EQ(config_error(R"({"axes":[{"node_id":1,"drive":{"timeouts_s":{"enable":2}}}]})").rfind(
                "config: axes[0].drive.timeouts_s.enable: unknown field", 0),
            0u);
  EXPECT_EQ(config_error(R"({"axes":[{"node_id":1,"drive":{"sdo_retries":11}}]})"),
            "config: axes[0].drive.sdo_retries: must be in [0, 10], got 11");
  EXPECT_EQ(config_error(R"({"host":{"end_nmt":"off"},"axes":[{"node_id":1}]})"),
            "config: host.end_nmt: must be \"stop\", \"pre_operational\" or \"none\", got \"off\"");
}

TEST(HostConfig, CorruptOrHostileConfigurationsAreRefusedWithReasons) {
  EXPECT_NE(config_error(R"({"axes":[{"node_id":1}])").find("config: not valid JSON"), std::string::npos);
  EXPECT_NE(config_error("\x01\xff garbage").find("not valid JSON"), std::string::npos);
  EXPECT_NE(config_error("[]").find("must be an object"), std::string::npos);
  EXPECT_NE(config_error("{}").find("axes: must be a non-empty array"), std::string::npos);
  EXPECT_NE(config_error(R"({"axes":[{}]})").find("axes[0].node_id: required"), std::string::npos);
  EXPECT_NE(config_error(R"({"axes":[{"node_id":128}]})").find("axes[0].node_id: must be in [1, 127]"),
            std::string::npos);
  EXPECT_NE(config_error(R"({"axes":[{"node_id":"1"}]})").find("axes[0].node_id: must be an integer"),
            std::string::npos);
  EXPECT_NE(config_error(R"({"axes":[{"node_id":1},{"node_id":1}]})").find("axes[1].node_id: node 1 is configured twice"),
            std::string::npos);
  EXPECT_NE(config_error(R"({"axes":[{"node_id":1,"counts_per_unit":-5}]})").find("axes[0].counts_per_unit: must be > 0"),
            std::string::npos);
  EXPECT_NE(config_error(R"({"host":{"cycle_period_s":1e9},"axes":[{"node_id":1}]})").find("host.cycle_period_s"),
            std::string::npos);
  EXPECT_NE(config_error(R"({"host":{"sync":1},"axes":[{"node_id":1}]})").find("host.sync: unknown field"),
            std::string::npos);
  // Deeply nested input is refused by the parser's error path, not a crash.
  std::string deep(100000, '[');
  EXPECT_FALSE(config_error(deep).empty());
  EXPECT_NE(config_error("x").find("config"), std::string::npos);
  try {
    load_host_config("/nonexistent/config.json");
    FAIL();
  } catch (const HostError& e) {
    EXPECT_NE(std::string(e.what()).find("cannot read"), std::string::npos);
  }
}

TEST(MoveProgram, ParsesMovesPerAxis) {
  const MoveProgram p = parse_program(R"({"repeat":2,"axes":[{"node_id":1,"moves":[
      {"to":40,"profile":"trapezoid","velocity":200,"acceleration":2000,"dwell_s":1},
      {"to":0,"profile":"s-curve","velocity":100,"acceleration":1000,"jerk":20000,"dwell_s":0.5}]}]})");
  ASSERT_EQ(p.axes.size(), 1u);
  ASSERT_EQ(p.axes[0].moves.size(), 2u);
  EXPECT_EQ(p.axes[0].moves[1].profile, sim::ProfileKind::s_curve);
  EXPECT_EQ(p.repeat, 2);
  ProgramPlayer player(p, {0.0});
  ASSERT_EQ(player.moves(0).size(), 4u);
  EXPECT_DOUBLE_EQ(player.target(0, 0.0), 0.0);
  EXPECT_DOUBLE_EQ(player.target(0, player.moves(0)[0].end_s + 0.1), 40.0);
  EXPECT_EQ(player.current(0)->number, 1);
  EXPECT_DOUBLE_EQ(player.target(0, player.end_s()), 0.0);
  EXPECT_EQ(player.current(0)->number, 4);
  EXPECT_TRUE(player.finished(player.end_s()));
}

TEST(MoveProgram, BadProgramsAreRefusedNamingTheField) {
  EXPECT_NE(program_error(R"({"axes":[{"node_id":1,"moves":[{"to":1,"velocity":0}]}]})")
                .find("program: axes[0].moves[0].velocity: must be > 0"),
            std::string::npos);
  EXPECT_NE(program_error(R"({"axes":[{"node_id":1,"moves":[{"to":1,"profile":"sine"}]}]})")
                .find("axes[0].moves[0].profile: unknown profile 'sine'"),
            std::string::npos);
  EXPECT_NE(program_error(R"({"axes":[{"node_id":1,"moves":[{"velocity":1}]}]})").find("moves[0].to: required"),
            std::string::npos);
  EXPECT_NE(program_error(R"({"axes":[{"node_id":1,"moves":[{"to":1,"speed":1}]}]})").find("speed: unknown field"),
            std::string::npos);
  EXPECT_NE(program_error(R"({"axes":[]})").find("axes: must be a non-empty array"), std::string::npos);
  EXPECT_NE(program_error("{").find("not valid JSON"), std::string::npos);
}

}  // namespace
}  // namespace autoshaper::host
