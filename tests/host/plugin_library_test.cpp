#include <sys/stat.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>

#include <gtest/gtest.h>

#include "autoshaper/host/plugin_library.hpp"
#include "autoshaper/host/private_file.hpp"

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

// Issue 15 row 7: a bare name went to dlopen (searched in LD_LIBRARY_PATH: a planted
// library's constructor ran as root before any check); a plugin anyone may replace was loaded.
TEST(PluginLibrary, RefusesABareNameAndAFileOthersMayReplace) {
  std::string why = refusal("libautoshaper_plugin.so");
  EXPECT_NE(why.find("give an absolute path"), std::string::npos) << why;
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("autoshaper-plugin-trust-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path copy = dir / "plugin.so";
  fs::copy_file(FAKE_PLUGIN_PASSTHROUGH, copy, fs::copy_options::overwrite_existing);
  ::chmod(dir.c_str(), 0755);
  ::chmod(copy.c_str(), 0666);
  why = refusal(copy.string());
  EXPECT_NE(why.find("refusing plugin"), std::string::npos) << why;
  EXPECT_NE(why.find("writable by others"), std::string::npos) << why;
  ::chmod(copy.c_str(), 0755);
  ::chmod(dir.c_str(), 0777);  // a folder anyone may write, no sticky bit
  why = refusal(copy.string());
  EXPECT_NE(why.find("is writable by others"), std::string::npos) << why;
  ::chmod(dir.c_str(), 0755);
  EXPECT_EQ(refusal(copy.string()), "");
  fs::remove_all(dir);
}

// Issue 15 row 7: --log followed a symlink and overwrote its target; with umask 000 the event
// file was rw-rw-rw-.
TEST(PrivateFile, IsCreatedAnewWithMode0640AndNeverFollowsASymlink) {
  namespace fs = std::filesystem;
  const fs::path dir = fs::temp_directory_path() / ("autoshaper-private-file-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const mode_t old = ::umask(0);
  std::ofstream out;
  open_private_file(out, (dir / "a.log").string(), "--log");
  out << "x\n";
  out.close();
  ::umask(old);
  struct stat st {};
  ASSERT_EQ(::stat((dir / "a.log").c_str(), &st), 0);
  EXPECT_EQ(st.st_mode & 07777, 0640u);
  std::ofstream again;
  try {
    open_private_file(again, (dir / "a.log").string(), "--log");
    ADD_FAILURE() << "an existing file was reused";
  } catch (const HostError& e) {
    EXPECT_NE(std::string(e.what()).find("never overwritten"), std::string::npos) << e.what();
  }
  std::ofstream(dir / "victim") << "keep\n";
  fs::create_symlink(dir / "victim", dir / "link.log");
  std::ofstream via_link;
  EXPECT_THROW(open_private_file(via_link, (dir / "link.log").string(), "--log"), HostError);
  std::ifstream victim(dir / "victim");
  std::string line;
  std::getline(victim, line);
  EXPECT_EQ(line, "keep");
  fs::remove_all(dir);
}

}  // namespace
}  // namespace autoshaper::host
