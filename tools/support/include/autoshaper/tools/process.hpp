// Running another program without a shell: argv goes to posix_spawnp as it is, so no name,
// title or environment variable is ever parsed as shell code.
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace autoshaper::tools {

struct ProcessRun {
  bool started = false;   // false: the program could not be run (not found, not executable)
  int exit_code = -1;     // the exit status; -1 when it was killed by a signal
  std::string out;        // standard output, unless it went to `stdout_fd`
  std::string err;        // standard error
};

// Runs argv[0] (searched in PATH when it has no '/') with `input` on its standard input.
// Standard output goes to `stdout_fd` when that is >= 0, else it is captured in `out`.
// Each captured stream keeps at most `max_capture_bytes`.
ProcessRun run_process(const std::vector<std::string>& argv, std::string_view input = {},
                       int stdout_fd = -1, std::size_t max_capture_bytes = 1 << 20);

}  // namespace autoshaper::tools
