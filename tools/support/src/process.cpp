#include "autoshaper/tools/process.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <memory>
#include <stdexcept>

extern char** environ;

namespace autoshaper::tools {
namespace {

// An anonymous file (tmpfile(): no name anyone else can open or replace).
using File = std::unique_ptr<std::FILE, int (*)(std::FILE*)>;

File anonymous_file() {
  File f(std::tmpfile(), &std::fclose);
  if (!f) throw std::runtime_error("cannot create a temporary file");
  // Only the dup2'ed copies reach the child (dup2 clears FD_CLOEXEC on the copy).
  ::fcntl(fileno(f.get()), F_SETFD, FD_CLOEXEC);
  return f;
}

std::string read_all(std::FILE* f, std::size_t limit) {
  std::string out;
  std::rewind(f);
  char buf[4096];
  std::size_t n = 0;
  while (out.size() < limit && (n = std::fread(buf, 1, sizeof buf, f)) > 0) {
    out.append(buf, std::min(n, limit - out.size()));
  }
  return out;
}

}  // namespace

ProcessRun run_process(const std::vector<std::string>& argv, std::string_view input, int stdout_fd,
                       std::size_t max_capture_bytes) {
  ProcessRun run;
  if (argv.empty()) return run;
  File in = anonymous_file(), out = anonymous_file(), err = anonymous_file();
  if (!input.empty() && std::fwrite(input.data(), 1, input.size(), in.get()) != input.size()) {
    throw std::runtime_error("cannot write a temporary file");
  }
  std::fflush(in.get());
  std::rewind(in.get());

  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fileno(in.get()), STDIN_FILENO);
  posix_spawn_file_actions_adddup2(&actions, stdout_fd >= 0 ? stdout_fd : fileno(out.get()), STDOUT_FILENO);
  posix_spawn_file_actions_adddup2(&actions, fileno(err.get()), STDERR_FILENO);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = -1;
  const int rc = posix_spawnp(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return run;
  int status = 0;
  while (waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) return run;
  }
  // glibc's posix_spawnp reports an exec failure as exit 127 of the child.
  run.started = !(WIFEXITED(status) && WEXITSTATUS(status) == 127);
  run.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  if (stdout_fd < 0) run.out = read_all(out.get(), max_capture_bytes);
  run.err = read_all(err.get(), max_capture_bytes);
  return run;
}

}  // namespace autoshaper::tools
