// SocketCAN tests on real vcan interfaces, with can-utils as independent peers: candump records
// what the channel sends, cansend injects frames (FD, error frames), cangen floods, canplayer
// replays what CandumpWriter wrote. They need vcan0 and vcan1 (tests/vcan/run-in-vm brings
// them up in a VM) and fail loudly, never skip, when those are missing.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <net/if.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <optional>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "alloc_counter.hpp"
#include "autoshaper/can_io/bus_error.hpp"
#include "autoshaper/can_io/candump.hpp"
#include "autoshaper/can_io/channel_poller.hpp"
#include "autoshaper/can_io/errors.hpp"
#include "autoshaper/can_io/socketcan_channel.hpp"

extern char** environ;

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

// ------------------------------------------------------------------ can-utils as child processes

// A child process whose stdout we read line by line without blocking.
class Peer {
 public:
  explicit Peer(std::vector<std::string> args) : args_(std::move(args)) {
    int pipe_fds[2];
    if (pipe2(pipe_fds, O_CLOEXEC) != 0) throw std::system_error(errno, std::system_category());
    posix_spawn_file_actions_t actions;
    posix_spawn_file_actions_init(&actions);
    posix_spawn_file_actions_adddup2(&actions, pipe_fds[1], STDOUT_FILENO);
    std::vector<char*> argv;
    for (auto& a : args_) argv.push_back(a.data());
    argv.push_back(nullptr);
    const int rc = posix_spawnp(&pid_, argv[0], &actions, nullptr, argv.data(), environ);
    posix_spawn_file_actions_destroy(&actions);
    ::close(pipe_fds[1]);
    out_fd_ = pipe_fds[0];
    if (rc != 0) {
      ::close(out_fd_);
      throw std::system_error(rc, std::system_category(), "cannot start " + args_[0]);
    }
  }
  ~Peer() {
    stop();
    if (out_fd_ >= 0) ::close(out_fd_);
  }
  Peer(const Peer&) = delete;
  Peer& operator=(const Peer&) = delete;

  // The next line of output, or nothing after `timeout` or at end of output.
  std::optional<std::string> read_line(std::chrono::milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    for (;;) {
      const auto nl = buffer_.find('\n');
      if (nl != std::string::npos) {
        std::string line = buffer_.substr(0, nl);
        buffer_.erase(0, nl + 1);
        return line;
      }
      const auto left =
          std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
      if (left.count() <= 0) return std::nullopt;
      pollfd p{out_fd_, POLLIN, 0};
      if (poll(&p, 1, static_cast<int>(left.count())) <= 0) continue;
      char chunk[4096];
      const ssize_t n = ::read(out_fd_, chunk, sizeof chunk);
      if (n <= 0) return std::nullopt;
      buffer_.append(chunk, static_cast<std::size_t>(n));
    }
  }

  // Waits for the process to end; its exit status, or -1 after the timeout (then killed).
  int wait(std::chrono::milliseconds timeout) {
    const auto deadline = Clock::now() + timeout;
    while (pid_ > 0) {
      int status = 0;
      const pid_t r = waitpid(pid_, &status, WNOHANG);
      if (r == pid_) {
        pid_ = -1;
        return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
      }
      if (Clock::now() > deadline) {
        stop();
        return -1;
      }
      std::this_thread::sleep_for(5ms);
    }
    return -1;
  }

  void stop() {
    if (pid_ <= 0) return;
    kill(pid_, SIGTERM);
    int status = 0;
    for (int i = 0; i < 200 && waitpid(pid_, &status, WNOHANG) == 0; ++i) {
      std::this_thread::sleep_for(5ms);
    }
    if (waitpid(pid_, &status, WNOHANG) == 0) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
    }
    pid_ = -1;
  }

 private:
  std::vector<std::string> args_;
  pid_t pid_ = -1;
  int out_fd_ = -1;
  std::string buffer_;
};

// Runs a command to completion; its exit status.
int run(std::vector<std::string> args, std::chrono::milliseconds timeout = 20s) {
  Peer p(std::move(args));
  while (p.read_line(10ms)) {
  }
  return p.wait(timeout);
}

// ------------------------------------------------------------------ helpers

CanFrame classic(std::uint32_t id, std::initializer_list<std::uint8_t> bytes, bool ext = false) {
  CanFrame f;
  f.id = id;
  f.extended = ext;
  f.len = static_cast<std::uint8_t>(bytes.size());
  std::copy(bytes.begin(), bytes.end(), f.data.begin());
  return f;
}

// Waits until the channel has a frame (epoll) and takes it.
std::optional<ReceivedFrame> receive_within(SocketCanChannel& ch,
                                            std::chrono::milliseconds timeout) {
  const auto deadline = Clock::now() + timeout;
  ChannelPoller poller;
  poller.add(ch);
  ReceivedFrame rx;
  for (;;) {
    if (ch.receive(rx)) return rx;
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - Clock::now());
    if (left.count() <= 0) return std::nullopt;
    std::array<CanChannel*, 1> ready{};
    poller.wait(ready, left);
  }
}

std::chrono::nanoseconds realtime_now() {
  timespec ts{};
  clock_gettime(CLOCK_REALTIME, &ts);
  return std::chrono::seconds{ts.tv_sec} + std::chrono::nanoseconds{ts.tv_nsec};
}

std::string temp_path(const std::string& name) {
  const char* dir = std::getenv("TMPDIR");
  return std::string(dir != nullptr ? dir : "/tmp") + "/autoshaper_" + std::to_string(getpid()) +
         "_" + name;
}

constexpr std::uint32_t kStartMarker = 0x7F0;
constexpr std::uint32_t kEndMarker = 0x7F1;

// Starts `candump -L <iface>` and waits until it demonstrably records (a marker frame shows).
std::unique_ptr<Peer> start_candump(SocketCanChannel& sender, const std::string& iface) {
  auto dump = std::make_unique<Peer>(std::vector<std::string>{"candump", "-L", iface});
  const auto deadline = Clock::now() + 10s;
  while (Clock::now() < deadline) {
    sender.send(classic(kStartMarker, {0xAA}));
    while (auto line = dump->read_line(100ms)) {
      if (line->find("7F0#AA") != std::string::npos) return dump;
    }
  }
  ADD_FAILURE() << "candump -L " << iface << " printed nothing within 10 s";
  return dump;
}

// Reads candump lines up to the end marker (start markers still in flight are skipped).
std::vector<std::string> candump_lines_until_end(Peer& dump) {
  std::vector<std::string> lines;
  while (auto line = dump.read_line(10s)) {
    if (line->find("7F1#") != std::string::npos) return lines;
    if (line->find("7F0#") != std::string::npos) continue;
    lines.push_back(*line);
  }
  ADD_FAILURE() << "candump did not show the end marker within 10 s";
  return lines;
}

struct Vcan : ::testing::Test {
  SocketCanOptions all_errors() {
    SocketCanOptions o;
    o.error_mask = error_class::kAll;
    return o;
  }
};

// ------------------------------------------------------------------ tests

TEST(SocketCanOpen, MissingInterfaceIsReportedClearly) {
  SocketCanChannel ch;
  std::error_code ec;
  EXPECT_FALSE(ch.open("nosuchcan9", {}, ec));
  EXPECT_EQ(ec, std::errc::no_such_device) << ec.message();
  EXPECT_FALSE(ch.is_open());
  try {
    SocketCanChannel thrown("nosuchcan9");
    FAIL() << "no exception";
  } catch (const std::system_error& e) {
    EXPECT_NE(std::string(e.what()).find("cannot open CAN interface 'nosuchcan9'"),
              std::string::npos)
        << e.what();
  }
  EXPECT_FALSE(ch.open("a_name_much_too_long_for_ifnamsiz", {}, ec));
  EXPECT_EQ(ec, CanErrc::interface_name_too_long);
  ReceivedFrame rx;
  EXPECT_FALSE(ch.receive(rx, ec));
  EXPECT_EQ(ec, CanErrc::not_open);
}

TEST_F(Vcan, OpensWithFdFramesAndReadsTheMtu) {
  SocketCanChannel ch("vcan0");
  EXPECT_TRUE(ch.is_open());
  EXPECT_EQ(ch.name(), "vcan0");
  EXPECT_TRUE(ch.fd_enabled());
  EXPECT_EQ(ch.interface_mtu(), 72) << "vcan's default MTU is CANFD_MTU";
  EXPECT_EQ(ch.interface_index(), if_nametoindex("vcan0"));
  EXPECT_GE(ch.native_handle(), 0);
}

TEST_F(Vcan, ReceivesWhatCansendInjectsWithKernelTimestamps) {
  SocketCanChannel ch("vcan0");
  const auto before = realtime_now();
  ASSERT_EQ(run({"cansend", "vcan0", "123#1122334455667788"}), 0);
  std::this_thread::sleep_for(300ms);  // the timestamp is the arrival time, not the read time
  auto rx = receive_within(ch, 5s);
  const auto after_read = realtime_now();
  ASSERT_TRUE(rx);
  EXPECT_EQ(rx->frame, classic(0x123, {0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88}));
  EXPECT_FALSE(rx->own);
  EXPECT_GE(rx->timestamp, before);
  EXPECT_LE(rx->timestamp, after_read - 250ms) << "timestamp not taken from SO_TIMESTAMPNS";

  ASSERT_EQ(run({"cansend", "vcan0", "1F334455#R3"}), 0);
  rx = receive_within(ch, 5s);
  ASSERT_TRUE(rx);
  EXPECT_TRUE(rx->frame.extended && rx->frame.remote);
  EXPECT_EQ(rx->frame.id, 0x1F334455u);
  EXPECT_EQ(rx->frame.len, 3);

  ASSERT_EQ(run({"cansend", "vcan0", "321##1000102030405060708090A0B"}), 0);
  rx = receive_within(ch, 5s);
  ASSERT_TRUE(rx);
  EXPECT_TRUE(rx->frame.fd);
  EXPECT_EQ(rx->frame.fd_flags & kFdBitRateSwitch, kFdBitRateSwitch);
  EXPECT_EQ(rx->frame.len, 12);
  EXPECT_EQ(rx->frame.data[11], 0x0B);
  EXPECT_EQ(ch.stats().frames_received, 3u);
}

TEST_F(Vcan, CandumpRecordsWhatTheChannelSendsAndReadsBackIdentically) {
  SocketCanOptions own;
  own.receive_own = true;
  SocketCanChannel ch("vcan0", own);
  auto dump = start_candump(ch, "vcan0");
  ReceivedFrame rx;
  while (ch.receive(rx)) {
  }

  std::vector<CanFrame> sent = {
      classic(0x080, {}),
      classic(0x201, {0x0F, 0x00, 0x10, 0x27, 0x00, 0x00}),
      classic(0x1ABCDE01, {0xDE, 0xAD}, /*ext=*/true),
      classic(0x701, {0x05}),
  };
  CanFrame rtr = classic(0x181, {});
  rtr.remote = true;
  rtr.len = 6;
  sent.push_back(rtr);
  CanFrame fd = classic(0x123, {});
  fd.fd = true;
  fd.fd_flags = kFdBitRateSwitch;
  fd.len = 16;
  for (std::uint8_t i = 0; i < 16; ++i) fd.data[i] = i;
  sent.push_back(fd);
  for (const auto& f : sent) ch.send(f);
  ch.send(classic(kEndMarker, {}));
  const auto lines = candump_lines_until_end(*dump);
  ASSERT_EQ(lines.size(), sent.size());

  // Our own confirmations, with their timestamps, to compare with candump's.
  std::vector<ReceivedFrame> confirmations;
  while (auto c = receive_within(ch, 1s)) {
    if (c->frame.id == kStartMarker || c->frame.id == kEndMarker) continue;
    EXPECT_TRUE(c->own);
    confirmations.push_back(*c);
  }
  ASSERT_EQ(confirmations.size(), sent.size());

  std::string log;
  for (const auto& l : lines) log += l + "\n";
  std::istringstream in(log);
  CandumpReader reader(in);
  std::ostringstream rewritten;
  CandumpWriter writer(rewritten);
  CandumpRecord r;
  std::size_t i = 0;
  while (reader.next(r)) {
    ASSERT_LT(i, sent.size());
    EXPECT_EQ(r.frame, sent[i]) << "candump line: " << lines[i];
    EXPECT_EQ(r.interface, "vcan0");
    const auto diff = r.timestamp - confirmations[i].timestamp;
    EXPECT_LT(std::chrono::abs(diff), 1ms) << "candump and SO_TIMESTAMPNS disagree: " << lines[i];
    writer.write(r);
    ++i;
  }
  EXPECT_EQ(i, sent.size());
  EXPECT_EQ(rewritten.str(), log) << "real candump output does not round-trip byte for byte";
}

TEST_F(Vcan, OwnMessagesComeBackFlaggedOthersNot) {
  SocketCanOptions own;
  own.receive_own = true;
  SocketCanChannel host("vcan0", own);
  SocketCanChannel other("vcan0");
  host.send(classic(0x205, {1, 2}));
  auto mine = receive_within(host, 5s);
  ASSERT_TRUE(mine);
  EXPECT_TRUE(mine->own);
  EXPECT_EQ(mine->frame, classic(0x205, {1, 2}));
  auto theirs = receive_within(other, 5s);
  ASSERT_TRUE(theirs);
  EXPECT_FALSE(theirs->own);
  // Without receive_own the sender gets nothing back.
  ReceivedFrame rx;
  other.send(classic(0x206, {}));
  std::this_thread::sleep_for(100ms);
  EXPECT_FALSE(other.receive(rx));
  auto at_host = receive_within(host, 5s);
  ASSERT_TRUE(at_host);
  EXPECT_FALSE(at_host->own);
}

TEST_F(Vcan, FiltersPassOnlyMatchingFramesAndEmptyFiltersNothing) {
  SocketCanOptions filtered;
  filtered.filters = {exact_standard_id(0x181), standard_id_mask(0x700, 0x780),
                      exact_extended_id(0x18FF0001)};
  SocketCanChannel rx_ch("vcan0", filtered);
  SocketCanOptions send_only;
  send_only.filters = {};
  SocketCanChannel tx("vcan0", send_only);
  for (const auto& f : {classic(0x181, {1}), classic(0x182, {2}), classic(0x181, {3}, true),
                        classic(0x18FF0001, {4}, true), classic(0x705, {5}), classic(0x080, {})}) {
    tx.send(f);
  }
  CanFrame rtr = classic(0x181, {});
  rtr.remote = true;
  tx.send(rtr);                     // the exact-id mask includes CAN_RTR_FLAG: not passed
  tx.send(classic(0x77F, {0xEE}));  // last one, passes the 0x700/0x780 mask
  std::vector<std::uint8_t> got;
  while (auto r = receive_within(rx_ch, 2s)) {
    got.push_back(r->frame.data[0]);
    if (r->frame.id == 0x77F) break;
  }
  EXPECT_EQ(got, (std::vector<std::uint8_t>{1, 4, 5, 0xEE}));
  ReceivedFrame rx;
  EXPECT_FALSE(tx.receive(rx)) << "a socket with an empty filter list received a frame";

  // Replacing the filters at run time.
  const CanFilter only_182[] = {exact_standard_id(0x182)};
  rx_ch.set_filters(only_182);
  tx.send(classic(0x181, {1}));
  tx.send(classic(0x182, {2}));
  auto r = receive_within(rx_ch, 2s);
  ASSERT_TRUE(r);
  EXPECT_EQ(r->frame.id, 0x182u);
}

TEST_F(Vcan, ErrorFramesFromCansendDecodeIntoBusEvents) {
  SocketCanChannel ch("vcan0", all_errors());
  struct Case {
    const char* text;
    std::optional<BusState> state;
    std::uint32_t cls;
  };
  const Case cases[] = {
      {"20000040#0000000000000000", BusState::bus_off, error_class::kBusOff},
      {"20000004#0020000000000000", BusState::error_passive, error_class::kController},
      {"20000004#0040000000000000", BusState::error_active, error_class::kController},
      {"20000100#0000000000000000", BusState::error_active, error_class::kRestarted},
      {"20000004#0100000000000000", std::nullopt, error_class::kController},  // rx overflow
  };
  for (const auto& c : cases) {
    ASSERT_EQ(run({"cansend", "vcan0", c.text}), 0) << c.text;
    auto rx = receive_within(ch, 5s);
    ASSERT_TRUE(rx) << "no error frame for " << c.text;
    ASSERT_TRUE(rx->frame.error) << c.text;
    const auto e = decode_error_frame(rx->frame);
    EXPECT_TRUE(e.has(c.cls)) << c.text << ": " << describe(e);
    EXPECT_EQ(e.state, c.state) << c.text << ": " << describe(e);
  }
  EXPECT_EQ(ch.stats().error_frames, std::size(cases));

  // Without an error mask, error frames stay away.
  SocketCanOptions none;
  none.error_mask = 0;
  SocketCanChannel deaf("vcan0", none);
  ASSERT_EQ(run({"cansend", "vcan0", "20000040#0000000000000000"}), 0);
  ASSERT_TRUE(receive_within(ch, 5s));
  ReceivedFrame rx;
  EXPECT_FALSE(deaf.receive(rx));
}

TEST_F(Vcan, CangenFloodIsCountedAsReceivedOrDropped) {
  SocketCanOptions small;
  small.receive_buffer_bytes = 4096;  // the kernel's minimum: most of the flood is dropped
  small.filters = {exact_standard_id(0x321), exact_standard_id(kEndMarker)};
  SocketCanChannel ch("vcan0", small);
  constexpr int kFrames = 20000;
  // Nothing reads while cangen floods, so the socket buffer overflows.
  ASSERT_EQ(run({"cangen", "vcan0", "-g", "0", "-n", std::to_string(kFrames), "-I", "321", "-L",
                 "8", "-D", "i"},
                120s),
            0)
      << "cangen failed (ENOBUFS on vcan?)";
  std::uint64_t received = 0;
  ReceivedFrame rx;
  while (ch.receive(rx)) received += rx.frame.id == 0x321 ? 1 : 0;
  // The drop count rides on the next frame queued after the drops: send one.
  SocketCanChannel tx("vcan0", SocketCanOptions{.filters = {}});
  tx.send(classic(kEndMarker, {}));
  auto last = receive_within(ch, 5s);
  ASSERT_TRUE(last);
  EXPECT_EQ(last->frame.id, kEndMarker);
  const auto stats = ch.stats();
  EXPECT_GT(received, 0u);
  EXPECT_GT(stats.receive_dropped, 0u) << "a 4 KiB receive buffer held 20000 frames?";
  EXPECT_EQ(received + stats.receive_dropped, static_cast<std::uint64_t>(kFrames))
      << "received " << received << ", dropped " << stats.receive_dropped;
  std::printf("[vcan] cangen flood of %d frames: %llu received, %llu dropped (SO_RXQ_OVFL)\n",
              kFrames, static_cast<unsigned long long>(received),
              static_cast<unsigned long long>(stats.receive_dropped));
}

// Not a timed test: it checks that nothing is lost when the reader keeps up, and prints the
// rate (relative figures only: the VM emulates the CPU). The sender never blocks on vcan, so
// on a starved guest (host load 8-10) it used to outrun the reader and overflow the receive
// buffer (127 of 20000 dropped). Now it is paced: at most kInFlight frames sent and not yet
// received, in a receive buffer sized for many times that, so a descheduled reader delays
// the test but cannot lose a frame; any drop is counted by SO_RXQ_OVFL and reported.
TEST_F(Vcan, SendReceiveThroughputWithoutLoss) {
  SocketCanChannel tx("vcan0", SocketCanOptions{.filters = {}});
  SocketCanOptions rx_options{.filters = {exact_standard_id(0x182)}};
  // Asks for 1 MiB; the kernel caps it at net.core.rmem_max (about 208 KiB by default, still
  // some 250 frames: several times kInFlight).
  rx_options.receive_buffer_bytes = 1 << 20;
  SocketCanChannel rx_ch("vcan0", rx_options);
  constexpr std::uint32_t kFrames = 20000;
  constexpr std::uint32_t kInFlight = 64;
  std::uint32_t received = 0;
  std::uint32_t in_order = 0;
  std::uint64_t paced_waits = 0;
  ReceivedFrame rx;
  std::error_code ec;
  auto take = [&](const ReceivedFrame& r) {
    std::uint32_t v = 0;
    std::memcpy(&v, r.frame.data.data(), 4);
    in_order += v == received ? 1 : 0;
    ++received;
  };
  const auto start = Clock::now();
  for (std::uint32_t i = 0; i < kFrames; ++i) {
    while (i - received >= kInFlight) {
      ++paced_waits;
      auto r = receive_within(rx_ch, 5s);
      ASSERT_TRUE(r) << "frame " << received << " not received within 5 s; dropped "
                     << rx_ch.stats().receive_dropped;
      take(*r);
    }
    CanFrame f = classic(0x182, {0, 0, 0, 0});
    std::memcpy(f.data.data(), &i, 4);
    while (!tx.send(f, ec)) {
      ASSERT_TRUE(is_busy(ec)) << ec.message();
      while (rx_ch.receive(rx, ec)) take(rx);
    }
    while (rx_ch.receive(rx, ec)) take(rx);
  }
  while (received < kFrames) {
    auto r = receive_within(rx_ch, 5s);
    if (!r) break;
    take(*r);
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  const auto dropped = rx_ch.stats().receive_dropped;
  EXPECT_EQ(dropped, 0u) << "the receive buffer overflowed with at most " << kInFlight
                         << " frames in flight";
  EXPECT_EQ(received, kFrames) << dropped << " dropped";
  EXPECT_EQ(in_order, kFrames);
  std::printf("[vcan] %u frames sent and received in %.3f s: %.0f frames/s (%llu busy sends, "
              "%llu waits for the reader)\n",
              kFrames, seconds, kFrames / seconds,
              static_cast<unsigned long long>(tx.stats().transmit_busy),
              static_cast<unsigned long long>(paced_waits));
}

TEST_F(Vcan, SendAndReceiveAllocateNothing) {
  SocketCanOptions own;
  own.receive_own = true;
  own.error_mask = error_class::kAll;
  SocketCanChannel ch("vcan0", own);
  std::error_code ec;
  ReceivedFrame rx;
  CanFrame fd = classic(0x123, {});
  fd.fd = true;
  fd.len = 64;
  const auto before = testing::allocation_count();
  std::uint64_t received = 0;
  for (int i = 0; i < 2000; ++i) {
    ch.send(i % 2 ? fd : classic(0x181, {1, 2, 3, 4}), ec);
    while (ch.receive(rx, ec)) ++received;
  }
  const auto allocations = testing::allocation_count() - before;
  EXPECT_EQ(allocations, 0u);
  EXPECT_GT(received, 0u);
}

TEST_F(Vcan, PollerReportsTheInterfaceThatHasFrames) {
  SocketCanChannel ch0("vcan0");
  SocketCanChannel ch1("vcan1");
  ChannelPoller poller;
  poller.add(ch0);
  poller.add(ch1);
  std::array<CanChannel*, 2> ready{};
  EXPECT_EQ(poller.wait(ready, 0ms), 0u);
  ASSERT_EQ(run({"cansend", "vcan1", "181#01"}), 0);
  ASSERT_EQ(poller.wait(ready, 5000ms), 1u);
  EXPECT_EQ(ready[0], &ch1);
  ReceivedFrame rx;
  EXPECT_TRUE(ch1.receive(rx));
  EXPECT_FALSE(ch0.receive(rx));
}

TEST_F(Vcan, CanplayerReplaysWhatCandumpWriterWrote) {
  std::vector<CanFrame> frames;
  for (std::uint8_t i = 0; i < 20; ++i) {
    frames.push_back(classic(0x181 + i % 4, {i, static_cast<std::uint8_t>(i * 3), 0x55}));
  }
  frames.push_back(classic(0x18DAF110, {0x02, 0x10, 0x01}, true));
  CanFrame rtr = classic(0x701, {});
  rtr.remote = true;
  frames.push_back(rtr);
  CanFrame fd = classic(0x300, {});
  fd.fd = true;
  fd.fd_flags = kFdBitRateSwitch;
  fd.len = 8;
  for (std::uint8_t i = 0; i < 8; ++i) fd.data[i] = static_cast<std::uint8_t>(0xF0 + i);
  frames.push_back(fd);

  const std::string path = temp_path("replay.log");
  {
    std::ofstream out(path);
    CandumpWriter writer(out);
    CandumpRecord r;
    r.interface = "can7";  // the logged interface, mapped to vcan1 below
    r.timestamp = std::chrono::seconds{1'700'000'000};
    for (const auto& f : frames) {
      r.frame = f;
      r.timestamp += 1ms;
      writer.write(r);
    }
  }
  SocketCanChannel ch("vcan1");
  ASSERT_EQ(run({"canplayer", "-I", path, "-t", "vcan1=can7"}), 0) << "canplayer refused the log";
  std::vector<CanFrame> got;
  while (got.size() < frames.size()) {
    auto rx = receive_within(ch, 5s);
    if (!rx) break;
    got.push_back(rx->frame);
  }
  std::remove(path.c_str());
  ASSERT_EQ(got.size(), frames.size());
  for (std::size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(got[i], frames[i]) << "frame " << i << ": " << format_frame_text(got[i]) << " vs "
                                 << format_frame_text(frames[i]);
  }
}

TEST_F(Vcan, InterfaceDownIsReportedAsNetworkDown) {
  ASSERT_EQ(geteuid(), 0u) << "this test sets vcan1 down and needs root (the VM runs as root)";
  SocketCanChannel ch("vcan1");
  ASSERT_EQ(run({"ip", "link", "set", "vcan1", "down"}), 0);
  // The kernel flags the bound socket (sk_err = ENETDOWN): the next receive reports it.
  std::error_code rx_ec;
  ReceivedFrame rx;
  const bool got = ch.receive(rx, rx_ec);
  // Sends fail while the interface is down, every time.
  std::error_code ec1, ec2;
  const bool sent1 = ch.send(classic(0x181, {1}), ec1);
  const bool sent2 = ch.send(classic(0x181, {1}), ec2);
  std::string thrown;
  try {
    ch.send(classic(0x181, {1}));
  } catch (const std::system_error& e) {
    thrown = e.what();
  }
  EXPECT_EQ(run({"ip", "link", "set", "vcan1", "up"}), 0) << "could not bring vcan1 back up";
  EXPECT_FALSE(got);
  EXPECT_EQ(rx_ec, std::errc::network_down) << rx_ec.message();
  EXPECT_FALSE(sent1);
  EXPECT_EQ(ec1, std::errc::network_down) << ec1.message();
  EXPECT_FALSE(sent2);
  EXPECT_EQ(ec2, std::errc::network_down) << ec2.message();
  EXPECT_NE(thrown.find("vcan1: cannot send frame 0x181: Network is down"), std::string::npos)
      << "'" << thrown << "'";
  // After the interface is back, the channel works again.
  std::error_code ec;
  EXPECT_FALSE(ch.receive(rx, ec));
  EXPECT_FALSE(ec) << ec.message();
  EXPECT_TRUE(ch.send(classic(0x181, {2}), ec)) << ec.message();
}

TEST_F(Vcan, ClassicOnlyInterfaceRefusesFdFrames) {
  ASSERT_EQ(geteuid(), 0u) << "this test changes vcan2's MTU and needs root";
  ASSERT_NE(if_nametoindex("vcan2"), 0u) << "vcan2 is missing (the VM brings up vcan0..vcan3)";
  ASSERT_EQ(run({"ip", "link", "set", "vcan2", "down"}), 0);
  ASSERT_EQ(run({"ip", "link", "set", "vcan2", "mtu", "16"}), 0);
  ASSERT_EQ(run({"ip", "link", "set", "vcan2", "up"}), 0);
  SocketCanChannel ch("vcan2");
  const int mtu = ch.interface_mtu();
  CanFrame fd = classic(0x123, {1, 2, 3});
  fd.fd = true;
  std::error_code ec;
  const bool fd_sent = ch.send(fd, ec);
  const std::error_code fd_ec = ec;
  const bool classic_sent = ch.send(classic(0x123, {1, 2, 3}), ec);
  run({"ip", "link", "set", "vcan2", "down"});
  run({"ip", "link", "set", "vcan2", "mtu", "72"});
  run({"ip", "link", "set", "vcan2", "up"});
  EXPECT_EQ(mtu, 16);
  EXPECT_FALSE(fd_sent);
  EXPECT_EQ(fd_ec, CanErrc::fd_not_supported) << fd_ec.message();
  EXPECT_TRUE(classic_sent) << ec.message();
}

TEST_F(Vcan, RawDlcOfClassicFramesPassesThrough) {
  SocketCanChannel tx("vcan0", SocketCanOptions{.filters = {}});
  SocketCanChannel rx_ch("vcan0");
  CanFrame f = classic(0x123, {1, 2, 3, 4, 5, 6, 7, 8});
  f.raw_dlc = 13;
  tx.send(f);
  auto rx = receive_within(rx_ch, 5s);
  ASSERT_TRUE(rx);
  EXPECT_EQ(rx->frame, f) << format_frame_text(rx->frame);
}

TEST_F(Vcan, CandumpExtraInfoMarksFramesFromThisHostWithT) {
  SocketCanChannel ch("vcan0");
  auto dump = std::make_unique<Peer>(std::vector<std::string>{"candump", "-L", "-x", "vcan0"});
  std::optional<std::string> marker;
  const auto deadline = Clock::now() + 10s;
  while (!marker && Clock::now() < deadline) {
    ch.send(classic(kStartMarker, {0xAA}));
    while (auto line = dump->read_line(100ms)) {
      if (line->find("7F0#AA") != std::string::npos) {
        marker = line;
        break;
      }
    }
  }
  ASSERT_TRUE(marker) << "candump -L -x printed nothing";
  CandumpRecord r;
  std::string error;
  ASSERT_TRUE(parse_candump_line(*marker, r, &error)) << *marker << ": " << error;
  EXPECT_EQ(r.direction, Direction::transmitted) << *marker;
  EXPECT_TRUE(r.to_received().own);
}

}  // namespace
}  // namespace autoshaper::can_io

int main(int argc, char** argv) {
  ::testing::InitGoogleTest(&argc, argv);
#ifdef GTEST_FLAG_GET
  if (GTEST_FLAG_GET(list_tests)) return RUN_ALL_TESTS();  // listing needs no interfaces
#else
  if (::testing::GTEST_FLAG(list_tests)) return RUN_ALL_TESTS();
#endif
  bool ok = true;
  for (const char* iface : {"vcan0", "vcan1"}) {
    if (if_nametoindex(iface) == 0) {
      std::fprintf(stderr,
                   "can_io_socketcan_tests: FATAL: CAN interface %s does not exist.\n"
                   "  These tests need vcan0 and vcan1 (a kernel with vcan; tests/vcan/run-in-vm "
                   "brings them up in a VM). They do not skip.\n",
                   iface);
      ok = false;
    }
  }
  for (const char* tool : {"candump", "cansend", "cangen", "canplayer"}) {
    const std::string path = std::string("/usr/bin/") + tool;
    if (access(path.c_str(), X_OK) != 0) {
      std::fprintf(stderr, "can_io_socketcan_tests: FATAL: %s not found (install can-utils)\n",
                   path.c_str());
      ok = false;
    }
  }
  if (!ok) return 1;
  return RUN_ALL_TESTS();
}
