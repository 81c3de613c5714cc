#include "autoshaper/host/plugin_library.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <array>
#include <cstring>
#include <cstddef>
#include <vector>

#include <fmt/format.h>

namespace autoshaper::host {

PluginLibrary::PluginLibrary(const std::string& path) : path_(path) {
  dlerror();
  handle_ = dlopen(path.c_str(), RTLD_NOW | RTLD_LOCAL);
  if (!handle_) {
    const char* why = dlerror();
    throw HostError(fmt::format("cannot load plugin '{}': {}", path, why ? why : "unknown error"));
  }
  void* symbol = dlsym(handle_, AUTOSHAPER_PLUGIN_ENTRY_SYMBOL);
  if (!symbol) {
    dlclose(handle_);
    handle_ = nullptr;
    throw HostError(fmt::format("'{}' is not an autoshaper plugin: it has no symbol {}", path,
                                AUTOSHAPER_PLUGIN_ENTRY_SYMBOL));
  }
  autoshaper_plugin_entry_fn entry = nullptr;
  static_assert(sizeof(entry) == sizeof(symbol));
  std::memcpy(&entry, &symbol, sizeof(entry));  // POSIX: object pointer to function pointer
  api_ = entry(AUTOSHAPER_ABI_MAJOR);
  auto refuse = [&](const std::string& why) {
    dlclose(handle_);
    handle_ = nullptr;
    api_ = nullptr;
    throw HostError(fmt::format("plugin '{}': ABI mismatch: {}", path, why));
  };
  if (!api_) {
    refuse(fmt::format("it refused ABI major {} (this host's); it was built for another major version",
                       AUTOSHAPER_ABI_MAJOR));
  }
  if (api_->abi_major != AUTOSHAPER_ABI_MAJOR) {
    refuse(fmt::format("its table says ABI major {}, this host speaks {}", api_->abi_major,
                       AUTOSHAPER_ABI_MAJOR));
  }
  if (api_->struct_size < offsetof(autoshaper_plugin_api, axis_count) + sizeof(api_->axis_count)) {
    refuse(fmt::format("its table is {} bytes, too small for ABI {}.0", api_->struct_size,
                       AUTOSHAPER_ABI_MAJOR));
  }
  if (!api_->create || !api_->destroy || !api_->activate || !api_->deactivate || !api_->process ||
      !api_->status_json || !api_->take_events || !api_->command || !api_->axis_count) {
    refuse("its table has a NULL function pointer");
  }
}

PluginLibrary::~PluginLibrary() {
  if (handle_) dlclose(handle_);
}

std::string PluginLibrary::describe() const {
  return fmt::format("{} {}, ABI {}.{}", api_->name ? api_->name : "?",
                     api_->version ? api_->version : "?", api_->abi_major, api_->abi_minor);
}

PluginInstance::PluginInstance(const PluginLibrary& library, const std::string& config_json)
    : api_(&library.api()) {
  std::array<char, 1024> error{};
  instance_ = api_->create(config_json.c_str(), error.data(), error.size());
  if (!instance_) {
    error.back() = '\0';
    throw HostError(fmt::format("plugin refused the configuration: {}",
                                error[0] ? error.data() : "(no reason given)"));
  }
}

PluginInstance::~PluginInstance() {
  deactivate();
  api_->destroy(instance_);
}

void PluginInstance::activate(double cycle_period_s) {
  std::array<char, 1024> error{};
  const int rc = api_->activate(instance_, cycle_period_s, error.data(), error.size());
  if (rc != AUTOSHAPER_OK) {
    error.back() = '\0';
    throw HostError(fmt::format("plugin refused to activate at {} s (code {}): {}", cycle_period_s,
                                rc, error[0] ? error.data() : "(no reason given)"));
  }
  active_ = true;
}

void PluginInstance::deactivate() noexcept {
  if (active_) api_->deactivate(instance_);
  active_ = false;
}

std::string PluginInstance::status_json() const {
  std::vector<char> buffer(16384);
  for (int attempt = 0; attempt < 4; ++attempt) {
    std::size_t needed = 0;
    const int rc = api_->status_json(instance_, buffer.data(), buffer.size(), &needed);
    if (rc == AUTOSHAPER_OK) return std::string(buffer.data());
    if (rc != AUTOSHAPER_BUFFER_TOO_SMALL) return {};
    buffer.resize(std::max(needed + 1, buffer.size() * 2));
  }
  return {};
}

std::string PluginInstance::take_events() {
  std::string out;
  std::vector<char> buffer(65536);
  for (int rounds = 0; rounds < 64; ++rounds) {
    std::size_t written = 0;
    const int rc = api_->take_events(instance_, buffer.data(), buffer.size(), &written);
    if (rc == AUTOSHAPER_BUFFER_TOO_SMALL && written == 0) {
      buffer.resize(buffer.size() * 4);
      continue;
    }
    if (rc != AUTOSHAPER_OK || written == 0) break;
    out.append(buffer.data(), written);
    if (written < buffer.size() / 2) break;  // drained
  }
  return out;
}

void PluginInstance::command(std::uint32_t axis, int command, const char* argument) {
  std::array<char, 512> error{};
  const int rc = api_->command(instance_, axis, command, argument, error.data(), error.size());
  if (rc != AUTOSHAPER_OK) {
    error.back() = '\0';
    throw HostError(fmt::format("plugin refused command {} on axis {} (code {}): {}", command, axis,
                                rc, error.data()));
  }
}

}  // namespace autoshaper::host
