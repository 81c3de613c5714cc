#include <gtest/gtest.h>

#include <sstream>

#include "autoshaper/can_io/candump.hpp"
#include "autoshaper/can_io/errors.hpp"
#include "autoshaper/can_io/in_process_bus.hpp"
#include "autoshaper/can_io/socketcan_channel.hpp"

namespace autoshaper::can_io {
namespace {

using namespace std::chrono_literals;

TEST(Options, DefaultsAreValid) {
  EXPECT_TRUE(FaultPlan{}.is_valid());
  EXPECT_TRUE(EndpointOptions{}.is_valid());
  EXPECT_TRUE(BusOptions{}.is_valid());
  EXPECT_TRUE(SocketCanOptions{}.is_valid());
  EXPECT_TRUE(CandumpReaderOptions{}.is_valid());
}

TEST(Options, InvalidFaultPlansAreRefusedWithTheReason) {
  std::string error;
  FaultPlan plan;
  plan.drop_probability = 1.5;
  EXPECT_FALSE(plan.is_valid(&error));
  EXPECT_EQ(error, "fault plan: drop_probability must be in [0, 1], got 1.5");
  plan = {};
  plan.jitter = -1ms;
  EXPECT_FALSE(plan.is_valid(&error));
  EXPECT_EQ(error, "fault plan: jitter must not be negative, got -1000000 ns");

  InProcessBus bus;
  auto& a = bus.add_endpoint("a");
  plan = {};
  plan.reorder_probability = -0.1;
  EXPECT_THROW(bus.set_faults(plan), std::invalid_argument);
  EXPECT_THROW(bus.set_faults(a, plan), std::invalid_argument);
  EXPECT_THROW(bus.add_endpoint("b", EndpointOptions{.receive_capacity = 0}),
               std::invalid_argument);
  EXPECT_THROW(InProcessBus(BusOptions{.in_flight_capacity = 0}), std::invalid_argument);
}

TEST(Options, InvalidReaderAndSocketCanOptions) {
  std::istringstream in;
  CandumpReaderOptions reader;
  reader.max_line_length = 10;
  EXPECT_THROW(CandumpReader(in, reader), std::invalid_argument);

  SocketCanOptions sc;
  sc.filters.assign(513, kAcceptAll);
  std::string error;
  EXPECT_FALSE(sc.is_valid(&error));
  EXPECT_EQ(error, "SocketCAN options: 513 filters, at most 512 (CAN_RAW_FILTER_MAX)");
  SocketCanChannel ch;
  std::error_code ec;
  EXPECT_FALSE(ch.open("vcan0", sc, ec));
  EXPECT_EQ(ec, std::errc::invalid_argument);
  try {
    ch.open("vcan0", sc);
    FAIL() << "no exception";
  } catch (const std::invalid_argument& e) {
    EXPECT_STREQ(e.what(),
                 "CAN interface 'vcan0': SocketCAN options: 513 filters, at most 512 "
                 "(CAN_RAW_FILTER_MAX)");
  }
}

// Runs anywhere: without kernel CAN support the socket cannot be made; with it, the interface
// does not exist. Either way the error names the interface and what to check.
TEST(SocketCanChannelHere, OpeningAMissingInterfaceFailsClearly) {
  SocketCanChannel ch;
  std::error_code ec;
  EXPECT_FALSE(ch.open("nosuchcan7", {}, ec));
  EXPECT_TRUE(ec == std::errc::address_family_not_supported || ec == std::errc::no_such_device)
      << ec.message();
  EXPECT_FALSE(ch.is_open());
  try {
    ch.open("nosuchcan7");
    FAIL() << "no exception";
  } catch (const std::system_error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("cannot open CAN interface 'nosuchcan7'"), std::string::npos) << what;
    EXPECT_TRUE(what.find("this kernel has no SocketCAN") != std::string::npos ||
                what.find("no such interface") != std::string::npos)
        << what;
  }
  CanFrame f;
  EXPECT_FALSE(ch.send(f, ec));
  EXPECT_EQ(ec, CanErrc::not_open);
  EXPECT_THROW(ch.send(f), std::system_error);
}

}  // namespace
}  // namespace autoshaper::can_io
