#include <gtest/gtest.h>

#include <array>
#include <thread>

#include "autoshaper/can_io/channel_poller.hpp"
#include "autoshaper/can_io/errors.hpp"
#include "autoshaper/can_io/in_process_bus.hpp"

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;

CanFrame frame(std::uint32_t id) {
  CanFrame f;
  f.id = id;
  return f;
}

TEST(ChannelPoller, ReportsTheChannelsWithPendingFrames) {
  InProcessBus bus1, bus2;
  EndpointOptions pollable;
  pollable.pollable = true;
  auto& host1 = bus1.add_endpoint("bus1", pollable);
  auto& drive1 = bus1.add_endpoint("drive1");
  auto& host2 = bus2.add_endpoint("bus2", pollable);
  auto& drive2 = bus2.add_endpoint("drive2");
  ChannelPoller poller;
  poller.add(host1);
  poller.add(host2);
  EXPECT_EQ(poller.size(), 2u);

  std::array<CanChannel*, 4> ready{};
  EXPECT_EQ(poller.wait(ready, 0ms), 0u);

  drive2.send(frame(0x182));
  ASSERT_EQ(poller.wait(ready, 100ms), 1u);
  EXPECT_EQ(ready[0], &host2);

  drive1.send(frame(0x181));
  EXPECT_EQ(poller.wait(ready, 100ms), 2u);

  ReceivedFrame rx;
  EXPECT_TRUE(host2.receive(rx));
  EXPECT_FALSE(host2.receive(rx));
  ASSERT_EQ(poller.wait(ready, 0ms), 1u);  // drained channels stop being readable
  EXPECT_EQ(ready[0], &host1);
  EXPECT_TRUE(host1.receive(rx));
  EXPECT_EQ(poller.wait(ready, 0ms), 0u);
}

TEST(ChannelPoller, WakesUpWhenAnotherThreadSends) {
  InProcessBus bus;
  auto& host = bus.add_endpoint("host", EndpointOptions{.pollable = true});
  auto& drive = bus.add_endpoint("drive");
  ChannelPoller poller;
  poller.add(host);
  std::thread sender([&] {
    std::this_thread::sleep_for(20ms);
    drive.send(frame(0x181));
  });
  std::array<CanChannel*, 1> ready{};
  const auto n = poller.wait(ready, 5000ms);
  sender.join();
  EXPECT_EQ(n, 1u);
}

TEST(ChannelPoller, RefusesChannelsWithoutHandleAndUnknownOnes) {
  InProcessBus bus;
  auto& plain = bus.add_endpoint("plain");
  auto& pollable = bus.add_endpoint("pollable", EndpointOptions{.pollable = true});
  ChannelPoller poller;
  std::error_code ec;
  EXPECT_FALSE(poller.add(plain, ec));
  EXPECT_EQ(ec, std::errc::bad_file_descriptor);
  EXPECT_THROW(poller.add(plain), std::system_error);
  EXPECT_FALSE(poller.remove(pollable, ec));
  EXPECT_EQ(ec, CanErrc::unknown_channel);
  EXPECT_TRUE(poller.add(pollable, ec));
  EXPECT_FALSE(poller.add(pollable, ec));
  EXPECT_EQ(ec, std::errc::file_exists);
  EXPECT_TRUE(poller.remove(pollable, ec));
  EXPECT_EQ(poller.size(), 0u);
}

}  // namespace
}  // namespace autoshaper::can_io
