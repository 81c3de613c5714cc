#include "autoshaper/can_io/frame.hpp"

#include <algorithm>

namespace autoshaper::can_io {
namespace {
constexpr std::uint8_t kFdLengths[16] = {0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64};
}

bool operator==(const CanFrame& a, const CanFrame& b) {
  if (a.id != b.id || a.extended != b.extended || a.remote != b.remote || a.fd != b.fd ||
      a.error != b.error || a.len != b.len || a.raw_dlc != b.raw_dlc) {
    return false;
  }
  constexpr std::uint8_t kFlagMask = kFdBitRateSwitch | kFdErrorStateIndicator;
  if (a.fd && (a.fd_flags & kFlagMask) != (b.fd_flags & kFlagMask)) return false;
  if (a.remote) return true;  // an RTR frame's len is the requested length, not payload
  const std::size_t n = std::min<std::size_t>(a.len, kFdMaxLen);
  return std::equal(a.data.begin(), a.data.begin() + static_cast<std::ptrdiff_t>(n),
                    b.data.begin());
}

std::uint32_t socketcan_id(const CanFrame& frame) noexcept {
  if (frame.error) return kErrorFlag | (frame.id & kErrorClassMask);
  std::uint32_t id =
      frame.extended ? (frame.id & kExtendedIdMask) | kExtendedFlag : (frame.id & kStandardIdMask);
  if (frame.remote) id |= kRemoteFlag;
  return id;
}

bool is_fd_length(std::size_t len) noexcept {
  return std::find(std::begin(kFdLengths), std::end(kFdLengths), len) != std::end(kFdLengths);
}

std::uint8_t fd_dlc_to_len(std::uint8_t dlc) noexcept { return kFdLengths[dlc & 0x0F]; }

std::uint8_t fd_len_to_dlc(std::size_t len) noexcept {
  for (std::uint8_t dlc = 0; dlc < 16; ++dlc) {
    if (kFdLengths[dlc] >= len) return dlc;
  }
  return 15;
}

const char* frame_problem(const CanFrame& frame) noexcept {
  if (frame.error) {
    if (frame.fd || frame.remote) return "an error frame is neither FD nor remote";
    if (frame.len > kClassicMaxLen) return "an error frame carries at most 8 data bytes";
    return nullptr;
  }
  if (frame.extended ? frame.id > kExtendedIdMask : frame.id > kStandardIdMask) {
    return frame.extended ? "extended identifier exceeds 29 bits"
                          : "standard identifier exceeds 11 bits";
  }
  if (frame.fd) {
    if (frame.remote) return "CAN FD has no remote frames";
    // Lengths between the DLC steps (e.g. 13) are accepted as the kernel accepts them; a
    // controller pads them to the next DLC length (fd_len_to_dlc), vcan passes them as they are.
    if (frame.len > kFdMaxLen) return "CAN FD payload exceeds 64 bytes";
    if (frame.raw_dlc != 0) return "a raw DLC applies to classic frames only";
    return nullptr;
  }
  if (frame.len > kClassicMaxLen) return "classic CAN payload exceeds 8 bytes";
  if (frame.raw_dlc != 0 && (frame.len != 8 || frame.raw_dlc < 9 || frame.raw_dlc > 15)) {
    return "a raw DLC must be 9..15 and needs a payload of 8 bytes";
  }
  return nullptr;
}

}  // namespace autoshaper::can_io
