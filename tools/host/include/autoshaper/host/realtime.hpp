// Real-time set-up for the cycle thread: locked memory and SCHED_FIFO, asked for and reported
// as granted or not (without CAP_SYS_NICE / a memlock limit both are usually refused; the
// host then runs anyway and says so).
#pragma once

#include <string>

namespace autoshaper::host {

struct RealtimeReport {
  bool memory_locked = false;
  std::string memory;     // "mlockall(MCL_CURRENT|MCL_FUTURE): locked" or the refusal
  bool fifo = false;
  int priority = 0;
  std::string scheduler;  // "SCHED_FIFO priority 80: granted" or the refusal
  std::string summary() const;
};

// For the calling thread.
RealtimeReport request_realtime(int priority);

// After request_realtime (the locked memory and the FIFO policy stay): becomes `user` (its
// primary group and supplementary groups) for the whole process, every thread, and checks
// that root cannot be regained. Returns what it did; throws HostError when it cannot.
std::string drop_privileges(const std::string& user);

}  // namespace autoshaper::host
