// Smoke test of the environment tests/vcan/run-in-vm provides: raw SocketCAN on vcan0 with
// nothing but the kernel's API (it must not depend on the project's can_io module). It proves
// that a CAN_RAW socket binds to vcan0, that the interface carries CAN FD (MTU 72), that own
// frames come back flagged MSG_CONFIRM with CAN_RAW_RECV_OWN_MSGS, that CAN_RAW_FD_FRAMES
// works, and that a second socket on the bus receives what the first one sends.
// The interface is $AUTOSHAPER_VCAN_IFACE, or vcan0.

#include <gtest/gtest.h>

#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <string>

namespace {

std::string interface_name() {
  const char* name = std::getenv("AUTOSHAPER_VCAN_IFACE");
  return name != nullptr && *name != '\0' ? name : "vcan0";
}

std::string error_text() { return std::strerror(errno); }

// A raw CAN socket, closed on destruction.
class RawSocket {
 public:
  RawSocket() : fd_(::socket(PF_CAN, SOCK_RAW, CAN_RAW)) {}
  RawSocket(const RawSocket&) = delete;
  RawSocket& operator=(const RawSocket&) = delete;
  ~RawSocket() {
    if (fd_ >= 0) ::close(fd_);
  }
  int fd() const { return fd_; }

  ifreq request(const std::string& iface) const {
    ifreq ifr{};
    std::memcpy(ifr.ifr_name, iface.c_str(), std::min(iface.size(), sizeof(ifr.ifr_name) - 1));
    return ifr;
  }

  bool bind_to(const std::string& iface) const {
    ifreq ifr = request(iface);
    if (::ioctl(fd_, SIOCGIFINDEX, &ifr) < 0) return false;
    sockaddr_can addr{};
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    return ::bind(fd_, reinterpret_cast<const sockaddr*>(&addr), sizeof(addr)) == 0;
  }

  bool set_option(int name, int value) const {
    return ::setsockopt(fd_, SOL_CAN_RAW, name, &value, sizeof(value)) == 0;
  }

  // Waits up to timeout_ms for a frame; returns the bytes read (or -1) and the recvmsg flags.
  ssize_t receive(void* frame, std::size_t size, int& flags, int timeout_ms = 2000) const {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, timeout_ms) != 1) {
      errno = ETIMEDOUT;
      return -1;
    }
    iovec iov{frame, size};
    sockaddr_can from{};
    msghdr msg{};
    msg.msg_name = &from;
    msg.msg_namelen = sizeof(from);
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    const ssize_t n = ::recvmsg(fd_, &msg, MSG_DONTWAIT);
    flags = msg.msg_flags;
    return n;
  }

 private:
  int fd_;
};

can_frame classic_frame() {
  can_frame frame{};
  frame.can_id = 0x123;
  frame.len = 4;
  const unsigned char data[] = {0xDE, 0xAD, 0xBE, 0xEF};
  std::memcpy(frame.data, data, sizeof(data));
  return frame;
}

canfd_frame fd_frame() {
  canfd_frame frame{};
  frame.can_id = 0x1F334455 | CAN_EFF_FLAG;
  frame.len = 12;
  frame.flags = CANFD_BRS;
  for (unsigned char i = 0; i < frame.len; ++i) frame.data[i] = static_cast<unsigned char>(0x11 * (i + 1));
  return frame;
}

TEST(VcanSmoke, RawSocketBindsToTheInterface) {
  RawSocket socket;
  ASSERT_GE(socket.fd(), 0) << "socket(PF_CAN, SOCK_RAW, CAN_RAW): " << error_text();
  ASSERT_TRUE(socket.bind_to(interface_name())) << "bind to " << interface_name() << ": " << error_text();
}

TEST(VcanSmoke, InterfaceHasTheCanFdMtu) {
  RawSocket socket;
  ASSERT_GE(socket.fd(), 0) << error_text();
  ifreq ifr = socket.request(interface_name());
  ASSERT_EQ(::ioctl(socket.fd(), SIOCGIFMTU, &ifr), 0) << "SIOCGIFMTU: " << error_text();
  EXPECT_EQ(ifr.ifr_mtu, static_cast<int>(CANFD_MTU));
}

TEST(VcanSmoke, OwnClassicFrameComesBackConfirmed) {
  RawSocket socket;
  ASSERT_TRUE(socket.set_option(CAN_RAW_RECV_OWN_MSGS, 1)) << "CAN_RAW_RECV_OWN_MSGS: " << error_text();
  ASSERT_TRUE(socket.bind_to(interface_name())) << error_text();
  const can_frame sent = classic_frame();
  ASSERT_EQ(::write(socket.fd(), &sent, sizeof(sent)), static_cast<ssize_t>(sizeof(sent))) << error_text();

  can_frame received{};
  int flags = 0;
  ASSERT_EQ(socket.receive(&received, sizeof(received), flags), static_cast<ssize_t>(CAN_MTU)) << error_text();
  EXPECT_TRUE(flags & MSG_CONFIRM) << "own frame not flagged MSG_CONFIRM";
  EXPECT_EQ(received.can_id, sent.can_id);
  ASSERT_EQ(received.len, sent.len);
  EXPECT_EQ(std::memcmp(received.data, sent.data, sent.len), 0);
}

TEST(VcanSmoke, FdFramesWithCanRawFdFrames) {
  RawSocket socket;
  ASSERT_TRUE(socket.set_option(CAN_RAW_FD_FRAMES, 1)) << "CAN_RAW_FD_FRAMES: " << error_text();
  ASSERT_TRUE(socket.set_option(CAN_RAW_RECV_OWN_MSGS, 1)) << error_text();
  ASSERT_TRUE(socket.bind_to(interface_name())) << error_text();
  const canfd_frame sent = fd_frame();
  ASSERT_EQ(::write(socket.fd(), &sent, sizeof(sent)), static_cast<ssize_t>(CANFD_MTU)) << error_text();

  canfd_frame received{};
  int flags = 0;
  ASSERT_EQ(socket.receive(&received, sizeof(received), flags), static_cast<ssize_t>(CANFD_MTU)) << error_text();
  EXPECT_TRUE(flags & MSG_CONFIRM);
  EXPECT_EQ(received.can_id, sent.can_id);
  EXPECT_TRUE(received.flags & CANFD_BRS);
  ASSERT_EQ(received.len, sent.len);
  EXPECT_EQ(std::memcmp(received.data, sent.data, sent.len), 0);
}

TEST(VcanSmoke, SecondSocketReceivesWithoutConfirmFlag) {
  RawSocket sender;
  RawSocket listener;
  ASSERT_TRUE(listener.set_option(CAN_RAW_FD_FRAMES, 1)) << error_text();
  ASSERT_TRUE(sender.bind_to(interface_name())) << error_text();
  ASSERT_TRUE(listener.bind_to(interface_name())) << error_text();
  const can_frame sent = classic_frame();
  ASSERT_EQ(::write(sender.fd(), &sent, sizeof(sent)), static_cast<ssize_t>(sizeof(sent))) << error_text();

  // With CAN_RAW_FD_FRAMES on, a classic frame still reads as CAN_MTU bytes.
  canfd_frame received{};
  int flags = 0;
  ASSERT_EQ(listener.receive(&received, sizeof(received), flags), static_cast<ssize_t>(CAN_MTU)) << error_text();
  EXPECT_FALSE(flags & MSG_CONFIRM);
  EXPECT_EQ(received.can_id, sent.can_id);
  EXPECT_EQ(std::memcmp(received.data, sent.data, sent.len), 0);

  // The sender does not see its own frame without CAN_RAW_RECV_OWN_MSGS.
  can_frame own{};
  EXPECT_LT(sender.receive(&own, sizeof(own), flags, 200), 0);
}

}  // namespace
