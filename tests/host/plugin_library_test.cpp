#include <string>

#include <gtest/gtest.h>

#include "autoshaper/host/plugin_library.hpp"

namespace autoshaper::host {
namespace {

std::string refusal(const std::string& path) {
  try {
    PluginLibrary lib(path);
  } catch (const HostError& e) {
    return e.what();
  }
  return "";
}

TEST(PluginLibrary, LoadsAPluginOfThisAbiAndRunsIt) {
  PluginLibrary lib(FAKE_PLUGIN_PASSTHROUGH);
  EXPECT_EQ(lib.describe(), "fake 0.0.1, ABI 1.0");
  PluginInstance inst(lib, R"({"axes":[{"node_id":1},{"node_id":2}]})");
  EXPECT_EQ(inst.axis_count(), 2u);
  double shaped = -1;
  EXPECT_EQ(inst.process(0, 0, 5.0, nullptr, &shaped), AUTOSHAPER_WRONG_STATE);
  inst.activate(0.001);
  EXPECT_EQ(inst.process(1, 0, 5.0, nullptr, &shaped), AUTOSHAPER_OK);
  EXPECT_EQ(shaped, 5.0);
  EXPECT_EQ(inst.take_events(), "{\"event\":\"fake\"}\n");
  EXPECT_EQ(inst.take_events(), "");
  EXPECT_NE(inst.status_json().find("\"calls\":1"), std::string::npos);
  EXPECT_THROW(inst.command(0, AUTOSHAPER_COMMAND_FREEZE, "on"), HostError);
}

TEST(PluginLibrary, RefusesAMissingFileWithTheLoadersReason) {
  const std::string why = refusal("/nonexistent/libautoshaper_plugin.so");
  EXPECT_NE(why.find("cannot load plugin '/nonexistent/libautoshaper_plugin.so'"), std::string::npos) << why;
  EXPECT_NE(why.find("No such file"), std::string::npos) << why;
}

TEST(PluginLibrary, RefusesALibraryWithoutTheEntrySymbol) {
  const std::string why = refusal(FAKE_PLUGIN_NO_ENTRY);
  EXPECT_NE(why.find("not an autoshaper plugin"), std::string::npos) << why;
  EXPECT_NE(why.find("autoshaper_plugin_entry"), std::string::npos) << why;
}

TEST(PluginLibrary, RefusesAnAbiMismatch) {
  std::string why = refusal(FAKE_PLUGIN_WRONG_ABI);
  EXPECT_NE(why.find("ABI mismatch"), std::string::npos) << why;
  EXPECT_NE(why.find("refused ABI major 1"), std::string::npos) << why;
  why = refusal(FAKE_PLUGIN_LYING_TABLE);
  EXPECT_NE(why.find("ABI mismatch: its table says ABI major 2, this host speaks 1"), std::string::npos) << why;
}

TEST(PluginInstance, RefusedConfigurationCarriesThePluginsReason) {
  PluginLibrary lib(FAKE_PLUGIN_PASSTHROUGH);
  try {
    PluginInstance inst(lib, R"({"axes":[{"node_id":1,"tolerance":7}]})");
    FAIL() << "accepted";
  } catch (const HostError& e) {
    EXPECT_STREQ(e.what(), "plugin refused the configuration: axes[0].tolerance: must be in (0, 0.5]");
  }
}

}  // namespace
}  // namespace autoshaper::host
