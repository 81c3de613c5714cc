#include "autoshaper/can_io/channel.hpp"

#include <fmt/format.h>

#include <system_error>

namespace autoshaper::can_io {

void CanChannel::send(const CanFrame& frame) {
  std::error_code ec;
  if (!send(frame, ec)) {
    throw std::system_error(ec, fmt::format("{}: cannot send frame 0x{:X}", name(), frame.id));
  }
}

bool CanChannel::receive(ReceivedFrame& out) {
  std::error_code ec;
  const bool got = receive(out, ec);
  if (ec) throw std::system_error(ec, fmt::format("{}: cannot receive", name()));
  return got;
}

void CanChannel::set_filters(std::span<const CanFilter> filters) {
  std::error_code ec;
  set_filters(filters, ec);
  if (ec) throw std::system_error(ec, fmt::format("{}: cannot set filters", name()));
}

CanFilter exact_standard_id(std::uint32_t id) noexcept {
  return {id & kStandardIdMask, kExtendedFlag | kRemoteFlag | kStandardIdMask, false};
}

CanFilter exact_extended_id(std::uint32_t id) noexcept {
  return {(id & kExtendedIdMask) | kExtendedFlag, kExtendedFlag | kRemoteFlag | kExtendedIdMask,
          false};
}

CanFilter standard_id_mask(std::uint32_t id, std::uint32_t mask) noexcept {
  return {id & kStandardIdMask, kExtendedFlag | kRemoteFlag | (mask & kStandardIdMask), false};
}

bool filter_matches(const CanFilter& filter, std::uint32_t id) noexcept {
  const bool match = (id & filter.mask) == (filter.id & filter.mask);
  return filter.invert ? !match : match;
}

bool filters_accept(std::span<const CanFilter> filters, const CanFrame& frame, bool join) noexcept {
  if (filters.empty()) return false;
  const std::uint32_t id = socketcan_id(frame);
  for (const CanFilter& f : filters) {
    const bool m = filter_matches(f, id);
    if (join && !m) return false;
    if (!join && m) return true;
  }
  return join;
}

}  // namespace autoshaper::can_io
