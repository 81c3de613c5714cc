#include "autoshaper/host/realtime.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>

#include <fmt/format.h>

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

}  // namespace autoshaper::host
