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

// Issue 12 item 1: an explicit "pdo" mapping, each PDO on top of the host's default.
TEST(HostConfig, ReadsAnExplicitPdoMapping) {
  const HostConfig c = parse_host_config(
      R"({"axes":[{"node_id":4,"drive":{"pdo":{"tpdo1":{"cob_id":420,"entries":["0x6041:00/16","6064/32"]},)"
      R"("tpdo2":{"transmission_type":2,"entries":["0x60F4/32","0x606C/32"]}}}}]})");
  ASSERT_TRUE(c.axes[0].pdo.has_value());
  const can_io::PdoMapping& m = *c.axes[0].pdo;
  EXPECT_EQ(m.rpdo1, can_io::PdoMapping::default_for(4).rpdo1);
  EXPECT_EQ(m.tpdo1.cob_id, 420u);
  ASSERT_EQ(m.tpdo1.count, 2u);
  EXPECT_EQ(m.tpdo1.entries[0], (can_io::PdoEntry{0x6041, 0, 16}));
  EXPECT_EQ(m.tpdo1.entries[1], (can_io::PdoEntry{0x6064, 0, 32}));
  EXPECT_TRUE(m.tpdo2.enabled);
  EXPECT_EQ(m.tpdo2.transmission_type, 2u);
  ASSERT_EQ(m.tpdo2.count, 2u);
  EXPECT_EQ(m.tpdo2.entries[1], (can_io::PdoEntry{0x606C, 0, 32}));
  EXPECT_EQ(c.plugin_config_json.find("pdo"), std::string::npos);

  const HostConfig off = parse_host_config(R"({"axes":[{"node_id":4,"drive":{"pdo":{"tpdo2":false}}}]})");
  EXPECT_FALSE(off.axes[0].pdo->tpdo2.enabled);
  EXPECT_EQ(off.axes[0].pdo->tpdo2.count, 0u);
  EXPECT_FALSE(parse_host_config(R"({"axes":[{"node_id":4}]})").axes[0].pdo.has_value());
}

TEST(HostConfig, BadPdoMappingsAreRefusedNamingTheEntry) {
  auto pdo = [](const std::string& body) {
    return config_error(R"({"axes":[{"node_id":1,"drive":{"pdo":)" + body + "}}]}");
  };
  EXPECT_EQ(pdo(R"({"tpdo1":{"entries":["0x6041/16","0x6064"]}})"),
            "config: axes[0].drive.pdo.tpdo1.entries[1]: must be \"INDEX[:SUB]/BITS\" in hexadecimal, e.g. "
            "\"0x6064/32\", got \"0x6064\"");
  EXPECT_EQ(pdo(R"({"tpdo1":{"entries":["0x6041/12"]}})"),
            "config: axes[0].drive.pdo.tpdo1.entries[0]: 0x6041/12: an entry has 8, 16 or 32 bits, got 12");
  EXPECT_NE(pdo(R"({"tpdo1":{"entries":["-0x6041/16"]}})").find("must be \"INDEX[:SUB]/BITS\""), std::string::npos);
  EXPECT_NE(pdo(R"({"tpdo1":{"entries":["0x16041/16"]}})").find("must be \"INDEX[:SUB]/BITS\""), std::string::npos);
  EXPECT_NE(pdo(R"({"tpdo1":{"entries":[]}})").find("tpdo1.entries: must be an array of 1 to 8 entries"),
            std::string::npos);
  EXPECT_NE(pdo(R"({"tpdo1":{"entries":["0x6041/32","0x6064/32","0x60F4/32"]}})").find("config: axes[0].drive.pdo.tpdo1: "),
            std::string::npos);
  EXPECT_EQ(pdo(R"({"tpdo1":{"cob_id":2048}})"), "config: axes[0].drive.pdo.tpdo1.cob_id: must be in [1, 2047], got 2048");
  EXPECT_EQ(pdo(R"({"rpdo1":false})"), "config: axes[0].drive.pdo.rpdo1: must be an object");
  EXPECT_EQ(pdo(R"({"tpdo3":{}})").rfind("config: axes[0].drive.pdo.tpdo3: unknown field", 0), 0u);
  EXPECT_EQ(pdo(R"({"tpdo2":{"bits":8}})").rfind("config: axes[0].drive.pdo.tpdo2.bits: unknown field", 0), 0u);
  // What the cycle needs, before anything goes on the bus.
  EXPECT_EQ(pdo(R"({"tpdo1":{"entries":["0x6041/16","0x606C/32"]}})"),
            "config: axes[0].drive.pdo.tpdo1: must map the statusword 0x6041 and the position 0x6064");
  EXPECT_EQ(pdo(R"({"rpdo1":{"entries":["0x6040/16"]}})"),
            "config: axes[0].drive.pdo.rpdo1: must map the controlword 0x6040 and the target 0x607A");
  EXPECT_EQ(pdo(R"({"tpdo1":{"transmission_type":2}})"),
            "config: axes[0].drive.pdo.tpdo1.transmission_type: must be 1 (every SYNC: the cyclic set-point "
            "and its position), got 2");
}

TEST(HostConfig, AnExplicitPdoMappingIsCheckedAgainstTheEds) {
  const std::string eds = AUTOSHAPER_CIA402_DEFAULT_DRIVE_EDS;
  auto with_eds = [&](const std::string& pdo) {
    return config_error(R"({"axes":[{"node_id":1,"drive":{"eds":")" + eds + R"(","pdo":)" + pdo + "}}]}");
  };
  EXPECT_NE(with_eds(R"({"tpdo2":{"entries":["0x606C/32","0x60F4/32"]}})")
                .find("axes[0].drive.pdo.tpdo2.entries[1]: 0x60F4:00 (Following error actual value) cannot be "
                      "mapped into a PDO, says "),
            std::string::npos);
  EXPECT_NE(with_eds(R"({"tpdo2":{"entries":["0x2000/32"]}})").find("tpdo2.entries[0]: 0x2000:00 is not in "),
            std::string::npos);
  EXPECT_NE(with_eds(R"({"tpdo1":{"entries":["0x6041/32","0x6064/32"]}})")
                .find("tpdo1.entries[0]: 0x6041:00 (Statusword) has 16 bits in "),
            std::string::npos);
  // The velocity can go in TPDO2 instead; a TPDO2 left at the default is left off (0x60F4).
  EXPECT_EQ(with_eds(R"({"tpdo2":{"entries":["0x606C/32"]}})"), "");
  EXPECT_EQ(with_eds(R"({"tpdo1":{"cob_id":400}})"), "");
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
