#include "autoshaper/host/private_file.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>

#include <fmt/format.h>

#include "autoshaper/host/plugin_library.hpp"

namespace autoshaper::host {

void open_private_file(std::ofstream& out, const std::string& path, const std::string& what) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_NOFOLLOW | O_CLOEXEC, 0640);
  if (fd < 0) {
    const int e = errno;
    throw HostError(fmt::format("{} '{}': cannot create it: {}{}", what, path, std::strerror(e),
                                e == EEXIST ? " (it is never overwritten: remove it or choose another name)" : ""));
  }
  // The umask may have cleared bits of 0640 but never adds any; set them exactly.
  if (::fchmod(fd, 0640) != 0) {
    const int e = errno;
    ::close(fd);
    throw HostError(fmt::format("{} '{}': cannot set its mode: {}", what, path, std::strerror(e)));
  }
  // The stream opens the very file created (the descriptor's /proc link), not the name again.
  out.open(fmt::format("/proc/self/fd/{}", fd), std::ios::out | std::ios::trunc | std::ios::binary);
  ::close(fd);
  if (!out) throw HostError(fmt::format("{} '{}': cannot write", what, path));
}

}  // namespace autoshaper::host
