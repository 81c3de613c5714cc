#include "autoshaper/host/realtime.hpp"

#include <grp.h>
#include <pthread.h>
#include <pwd.h>
#include <sched.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <vector>

#include <fmt/format.h>

#include "autoshaper/host/plugin_library.hpp"

namespace autoshaper::host {

std::string RealtimeReport::summary() const {
  return fmt::format("real-time: {}; {}{}", memory, scheduler,
                     memory_locked && fifo ? "" : " (running without real-time guarantees)");
}

RealtimeReport request_realtime(int priority) {
  RealtimeReport r;
  r.priority = priority;
  if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
    r.memory_locked = true;
    r.memory = "mlockall(MCL_CURRENT|MCL_FUTURE): memory locked";
  } else {
    const int e = errno;
    r.memory = fmt::format("mlockall refused ({}: {}){}", strerrorname_np(e), std::strerror(e),
                           e == ENOMEM || e == EPERM ? ", raise RLIMIT_MEMLOCK or run with CAP_IPC_LOCK" : "");
  }
  sched_param p{};
  p.sched_priority = priority;
  const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &p);
  if (rc == 0) {
    r.fifo = true;
    r.scheduler = fmt::format("SCHED_FIFO priority {}: granted", priority);
  } else {
    r.scheduler = fmt::format("SCHED_FIFO priority {} refused ({}: {}){}", priority,
                              strerrorname_np(rc), std::strerror(rc),
                              rc == EPERM ? ", needs CAP_SYS_NICE or an rtprio limit" : "");
  }
  return r;
}

std::string drop_privileges(const std::string& user) {
  passwd pw{};
  passwd* found = nullptr;
  std::vector<char> buf(16384);
  if (getpwnam_r(user.c_str(), &pw, buf.data(), buf.size(), &found) != 0 || !found)
    throw HostError(fmt::format("--run-as '{}': no such user", user));
  if (pw.pw_uid == 0) throw HostError(fmt::format("--run-as '{}': that is root", user));
  auto failed = [&](const char* step) {
    const int e = errno;
    return HostError(fmt::format("--run-as '{}': {} failed: {}", user, step, std::strerror(e)));
  };
  // Groups before the user id (afterwards there is no right left to change them).
  if (initgroups(pw.pw_name, pw.pw_gid) != 0) throw failed("initgroups");
  if (setresgid(pw.pw_gid, pw.pw_gid, pw.pw_gid) != 0) throw failed("setresgid");
  if (setresuid(pw.pw_uid, pw.pw_uid, pw.pw_uid) != 0) throw failed("setresuid");
  if (setuid(0) == 0 || geteuid() == 0) throw HostError(fmt::format("--run-as '{}': root could be regained", user));
  return fmt::format("privileges: running as {} (uid {}, gid {}); memory lock and SCHED_FIFO kept",
                     user, pw.pw_uid, pw.pw_gid);
}

}  // namespace autoshaper::host
