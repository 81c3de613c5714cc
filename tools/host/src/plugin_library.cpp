#include "autoshaper/host/plugin_library.hpp"

#include <dlfcn.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdlib>
#include <string>

#include <algorithm>
#include <array>
#include <cstring>
#include <cstddef>
#include <vector>

#include <fmt/format.h>

namespace autoshaper::host {

namespace {

// Who may have put code at `st`: root or this user, and nobody else may write it.
std::string untrusted_because(const struct stat& st, bool directory) {
  const uid_t me = geteuid();
  if (st.st_uid != 0 && st.st_uid != me)
    return fmt::format("owned by uid {}, neither root nor this user ({})", st.st_uid, me);
  // A world-writable folder with the sticky bit (/tmp) still lets others add files but not
  // replace ours; the file itself must then be ours (checked on the file).
  if ((st.st_mode & S_IWOTH) != 0 && !(directory && (st.st_mode & S_ISVTX) != 0))
    return "writable by others";
  if ((st.st_mode & S_IWGRP) != 0 && st.st_gid != 0 && st.st_gid != getegid())
    return fmt::format("writable by group {}", st.st_gid);
  return {};
}

// Opens the plugin file for dlopen: an absolute path (a bare name would be searched in
// LD_LIBRARY_PATH and run the constructor of whatever is found first, as root), a regular
// file, it and every folder above it owned by root or this user and writable by nobody else.
// Returns the resolved path: with every folder up to / writable only by root or this user,
// nobody else can swap the file between this check and dlopen.
std::string trusted_plugin_path(const std::string& path) {
  if (path.empty() || path.front() != '/')
    throw HostError(fmt::format("cannot load plugin '{}': give an absolute path (a bare name is "
                                "searched in LD_LIBRARY_PATH)", path));
  char resolved[PATH_MAX];
  if (!realpath(path.c_str(), resolved))
    throw HostError(fmt::format("cannot load plugin '{}': {}", path, std::strerror(errno)));
  const int fd = ::open(resolved, O_RDONLY | O_CLOEXEC | O_NOFOLLOW);
  if (fd < 0) throw HostError(fmt::format("cannot load plugin '{}': {}", path, std::strerror(errno)));
  struct stat st {};
  std::string why;
  if (fstat(fd, &st) != 0) why = std::strerror(errno);
  else if (!S_ISREG(st.st_mode)) why = "not a regular file";
  else why = untrusted_because(st, false);
  // The folders from the file's up to /.
  for (std::string dir = resolved; why.empty() && dir.size() > 1;) {
    dir.erase(std::max<std::size_t>(dir.rfind('/'), 1));
    struct stat ds {};
    if (lstat(dir.c_str(), &ds) != 0) {
      why = fmt::format("folder '{}': {}", dir, std::strerror(errno));
    } else if (const std::string w = untrusted_because(ds, true); !w.empty()) {
      why = fmt::format("folder '{}' is {}", dir, w);
    }
  }
  if (!why.empty()) {
    ::close(fd);
    throw HostError(fmt::format("refusing plugin '{}' ({}): {}", path, resolved, why));
  }
  ::close(fd);
  return resolved;
}

}  // namespace

PluginLibrary::PluginLibrary(const std::string& path) : path_(path) {
  const std::string resolved = trusted_plugin_path(path);
  dlerror();
  handle_ = dlopen(resolved.c_str(), RTLD_NOW | RTLD_LOCAL);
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
