#include "autoshaper/can_io/sdo_client.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cassert>

namespace autoshaper::can_io {

std::string describe(const SdoResult& r, std::uint8_t node) {
  const std::string op =
      r.write ? fmt::format("SDO write 0x{:04X}:{:02X} = 0x{:X}", r.index, r.subindex, r.value)
              : fmt::format("SDO read 0x{:04X}:{:02X}", r.index, r.subindex);
  if (!r.error) {
    if (r.segmented && r.write)
      return fmt::format("node {}: SDO write 0x{:04X}:{:02X} ({} bytes, segmented) done", node,
                         r.index, r.subindex, r.length);
    if (r.segmented)
      return fmt::format("node {}: {} = {} bytes (segmented)", node, op, r.length);
    if (r.write) return fmt::format("node {}: {} done", node, op);
    return fmt::format("node {}: {} = 0x{:X} ({} bytes)", node, op, r.value, r.size);
  }
  switch (static_cast<CanopenErrc>(r.error.value())) {
    case CanopenErrc::sdo_abort:
      return fmt::format("node {}: {} aborted by the server: 0x{:08X} ({})", node, op, r.abort_code,
                         sdo_abort_name(r.abort_code));
    case CanopenErrc::sdo_timeout:
      return fmt::format("node {}: {} timed out: no reply after {} attempt(s)", node, op,
                         r.attempts);
    case CanopenErrc::sdo_wrong_object:
      return fmt::format(
          "node {}: {} answered for another object 0x{:04X}:{:02X} (command "
          "0x{:02X})",
          node, op, r.reply.index, r.reply.subindex, r.reply.command);
    case CanopenErrc::sdo_unexpected_reply:
      return fmt::format("node {}: {} got an unexpected reply (command 0x{:02X}: {})", node, op,
                         r.reply.command,
                         r.reply.kind == SdoKind::segment ? "segment / toggle protocol"
                                                          : "wrong command specifier");
    case CanopenErrc::sdo_not_expedited:
      return fmt::format(
          "node {}: {} answered with a segmented upload (command 0x{:02X}), only "
          "expedited transfers are supported",
          node, op, r.reply.command);
    default:
      return fmt::format("node {}: {} failed: {}", node, op, r.error.message());
  }
}

SdoClient::SdoClient(std::uint8_t node, SdoClientOptions options) : node_(node), options_(options) {
  assert(valid_node_id(node));
}

bool SdoClient::read(std::uint16_t index, std::uint8_t subindex, std::chrono::nanoseconds now,
                     FrameSink& out) noexcept {
  return start(false, index, subindex, 0, 0, now, out);
}

bool SdoClient::write(std::uint16_t index, std::uint8_t subindex, std::uint32_t value,
                      std::uint8_t size, std::chrono::nanoseconds now, FrameSink& out) noexcept {
  assert(size >= 1 && size <= 4);
  return start(true, index, subindex, value, size, now, out);
}

bool SdoClient::write_bytes(std::uint16_t index, std::uint8_t subindex,
                            std::span<const std::uint8_t> data, std::chrono::nanoseconds now,
                            FrameSink& out) noexcept {
  if (status_ == SdoStatus::pending || data.empty() || data.size() > kSdoMaxBytes) return false;
  if (data.size() <= 4) {
    std::uint32_t v = 0;
    for (std::size_t k = 0; k < data.size(); ++k) v |= static_cast<std::uint32_t>(data[k]) << (8 * k);
    return write(index, subindex, v, static_cast<std::uint8_t>(data.size()), now, out);
  }
  std::copy(data.begin(), data.end(), buffer_.begin());
  buffer_size_ = data.size();
  download_segmented_ = true;
  return start(true, index, subindex, 0, 0, now, out);
}

bool SdoClient::start(bool write, std::uint16_t index, std::uint8_t subindex, std::uint32_t value,
                      std::uint8_t size, std::chrono::nanoseconds now, FrameSink& out) noexcept {
  if (status_ == SdoStatus::pending) return false;
  send_owed_abort(out);  // before the new request: the abort names the old transfer
  // late_ survives acknowledge() and the start of this transfer: it was noted when the
  // previous one finished (finish()), whatever the caller did with the result since.
  result_ = SdoResult{};
  segments_ = Segments::none;
  segment_due_ = false;
  toggle_ = false;
  sent_ = 0;
  expected_size_ = 0;
  if (download_segmented_) {
    result_.segmented = true;
    result_.length = buffer_size_;
    download_segmented_ = false;
  } else {
    buffer_size_ = 0;
  }
  result_.write = write;
  result_.index = index;
  result_.subindex = subindex;
  result_.value = value;
  result_.size = size;
  status_ = SdoStatus::pending;
  send_request(now, out);
  return true;
}

bool SdoClient::send_request(std::chrono::nanoseconds now, FrameSink& out) noexcept {
  CanFrame f;
  if (result_.write && result_.segmented) {
    // Initiate a segmented download with the size indicated (0x21).
    f = encode_sdo_download_request(node_, result_.index, result_.subindex,
                                    static_cast<std::uint32_t>(result_.length), 4);
    f.data[0] = 0x21;
  } else if (result_.write) {
    f = encode_sdo_download_request(node_, result_.index, result_.subindex, result_.value,
                                    result_.size);
  } else {
    f = encode_sdo_upload_request(node_, result_.index, result_.subindex);
  }
  ++result_.attempts;
  deadline_ = now + options_.timeout;
  // A refused frame is treated like a lost one: the timeout resends it.
  return out.push(f);
}

void SdoClient::fail(CanopenErrc e) noexcept {
  result_.error = make_error_code(e);
  status_ = SdoStatus::failed;
  segments_ = Segments::none;
  segment_due_ = false;
}

void SdoClient::send_segment(std::chrono::nanoseconds now, FrameSink& out) noexcept {
  CanFrame f;
  f.id = kSdoRequestBase + node_;
  f.len = 8;
  f.data = {};
  const auto t = static_cast<std::uint8_t>(toggle_ ? 0x10 : 0x00);
  if (segments_ == Segments::upload) {
    f.data[0] = static_cast<std::uint8_t>(0x60 | t);  // upload segment request
  } else {
    const std::size_t k = std::min<std::size_t>(7, buffer_size_ - sent_);
    const bool last = sent_ + k == buffer_size_;
    f.data[0] = static_cast<std::uint8_t>(t | (7 - k) << 1 | (last ? 1 : 0));
    std::copy_n(buffer_.begin() + static_cast<std::ptrdiff_t>(sent_), k, f.data.begin() + 1);
  }
  deadline_ = now + options_.timeout;
  segment_due_ = !out.push(f);  // a refused frame goes out on the next poll
  if (!segment_due_ && segments_ == Segments::download) {
    sent_ += std::min<std::size_t>(7, buffer_size_ - sent_);
  }
}

// A reply while segments are being exchanged (segments_ != none).
void SdoClient::on_segment(const SdoMessage& m) noexcept {
  const unsigned scs = m.command >> 5;
  const bool t = (m.command & 0x10) != 0;
  const bool upload = segments_ == Segments::upload;
  if ((upload && scs != 0) || (!upload && scs != 1)) {
    fail(CanopenErrc::sdo_unexpected_reply);
    owe_abort(sdo_abort::kInvalidCommand);
    return;
  }
  if (t != toggle_) {
    fail(CanopenErrc::sdo_unexpected_reply);
    owe_abort(sdo_abort::kToggleBit);
    return;
  }
  toggle_ = !toggle_;
  if (!upload) {
    if (sent_ < buffer_size_) {
      segment_due_ = true;
      return;
    }
    status_ = SdoStatus::done;
    segments_ = Segments::none;
    finish_with_late_answers(result_.attempts - 1);
    return;
  }
  // Upload segment response: bytes 1..7-n carry data, bit 0 marks the last segment.
  const std::size_t k = 7 - ((m.command >> 1) & 0x07);
  const bool last = (m.command & 0x01) != 0;
  if (buffer_size_ + k > buffer_.size()) {
    fail(CanopenErrc::sdo_abort);
    result_.abort_code = sdo_abort::kOutOfMemory;
    owe_abort(sdo_abort::kOutOfMemory);
    return;
  }
  // The decoded message keeps the raw bytes 1..7 in index, subindex and value.
  const std::uint8_t bytes[7] = {
      static_cast<std::uint8_t>(m.index),        static_cast<std::uint8_t>(m.index >> 8),
      m.subindex,                                static_cast<std::uint8_t>(m.value),
      static_cast<std::uint8_t>(m.value >> 8),   static_cast<std::uint8_t>(m.value >> 16),
      static_cast<std::uint8_t>(m.value >> 24)};
  std::copy_n(bytes, k, buffer_.begin() + static_cast<std::ptrdiff_t>(buffer_size_));
  buffer_size_ += k;
  result_.length = buffer_size_;
  if (!last) {
    segment_due_ = true;
    return;
  }
  segments_ = Segments::none;
  if (expected_size_ != 0 && expected_size_ != buffer_size_) {
    fail(CanopenErrc::sdo_unexpected_reply);  // the transfer is over: nothing to abort
    return;
  }
  status_ = SdoStatus::done;
  finish_with_late_answers(result_.attempts - 1);
}

void SdoClient::finish_with_late_answers(unsigned due) noexcept {
  // Each resent request may still be answered, after this transfer and possibly while the
  // next is pending. A transfer without resends leaves the older record: its answers may
  // still be on their way.
  if (due > 0) late_ = LateAnswers{result_.write, result_.index, result_.subindex, due};
}

bool SdoClient::on_frame(const CanFrame& frame) noexcept {
  if (frame.id != kSdoReplyBase + node_ || frame.extended || frame.remote || frame.error) {
    return false;
  }
  SdoMessage m;
  const DecodeStatus s = decode_sdo(frame, node_, false, m);
  if (status_ != SdoStatus::pending) {
    if (s && late_.due > 0 && m.index == late_.index && m.subindex == late_.subindex) --late_.due;
    ++stray_replies_;
    return true;
  }
  if (!s) {
    // An SDO frame that is not 8 bytes: not a valid reply.
    m.command = frame.len > 0 ? frame.data[0] : 0;
    m.kind = SdoKind::other;
    result_.reply = m;
    fail(CanopenErrc::sdo_unexpected_reply);
    return true;
  }
  if (segments_ != Segments::none) {
    if (m.kind == SdoKind::abort) {
      result_.reply = m;
      result_.abort_code = m.value;
      segments_ = Segments::none;
      fail(CanopenErrc::sdo_abort);
      return true;
    }
    // Another answer to a resent initiate request: late, not a segment.
    if ((m.kind == SdoKind::upload_segmented || m.kind == SdoKind::download_reply) &&
        m.index == result_.index && m.subindex == result_.subindex) {
      ++stray_replies_;
      return true;
    }
    result_.reply = m;
    on_segment(m);
    if (status_ != SdoStatus::pending) segments_ = Segments::none;
    return true;
  }
  const SdoKind late_kind = late_.write ? SdoKind::download_reply : SdoKind::upload_reply;
  if (late_.due > 0 && m.kind == late_kind && m.index == late_.index &&
      m.subindex == late_.subindex &&
      (m.index != result_.index || m.subindex != result_.subindex || late_.write != result_.write)) {
    --late_.due;
    ++stray_replies_;
    return true;
  }
  result_.reply = m;
  if (m.kind == SdoKind::abort) {
    // An abort for another object still ends our transfer: the server has only one.
    result_.abort_code = m.value;
    fail(CanopenErrc::sdo_abort);
    return true;
  }
  if (m.index != result_.index || m.subindex != result_.subindex) {
    if (m.kind == SdoKind::segment) {
      fail(CanopenErrc::sdo_unexpected_reply);
    } else {
      fail(CanopenErrc::sdo_wrong_object);
    }
    owe_abort(sdo_abort::kInvalidCommand);
    return true;
  }
  if (result_.write) {
    if (m.kind != SdoKind::download_reply) {
      fail(CanopenErrc::sdo_unexpected_reply);
      owe_abort(sdo_abort::kInvalidCommand);
      return true;
    }
    if (result_.segmented) {  // the server is ready for the segments
      segments_ = Segments::download;
      segment_due_ = true;
      return true;
    }
    status_ = SdoStatus::done;
    finish_with_late_answers(result_.attempts - 1);
    return true;
  }
  switch (m.kind) {
    case SdoKind::upload_reply:
      result_.value = m.value;
      result_.size = m.size;
      buffer_size_ = m.size != 0 ? m.size : 4;
      for (std::size_t k = 0; k < buffer_size_; ++k)
        buffer_[k] = static_cast<std::uint8_t>(m.value >> (8 * k));
      status_ = SdoStatus::done;
      finish_with_late_answers(result_.attempts - 1);
      return true;
    case SdoKind::upload_segmented:
      // Size indicated (bit 0): bytes 4..7. More than the buffer holds: release the server.
      expected_size_ = (m.command & 0x01) != 0 ? m.value : 0;
      result_.segmented = true;
      if (expected_size_ > buffer_.size()) {
        result_.abort_code = sdo_abort::kOutOfMemory;
        fail(CanopenErrc::sdo_abort);
        owe_abort(sdo_abort::kOutOfMemory);
        return true;
      }
      segments_ = Segments::upload;
      segment_due_ = true;  // the first segment request goes out on the next poll
      return true;
    default:
      fail(CanopenErrc::sdo_unexpected_reply);
      owe_abort(sdo_abort::kInvalidCommand);
      return true;
  }
}

void SdoClient::owe_abort(std::uint32_t code) noexcept {
  owed_abort_ = encode_sdo_abort(node_, true, result_.index, result_.subindex, code);
  owe_abort_ = true;
}

void SdoClient::send_owed_abort(FrameSink& out) noexcept {
  if (owe_abort_ && out.push(owed_abort_)) owe_abort_ = false;
}

void SdoClient::poll(std::chrono::nanoseconds now, FrameSink& out) noexcept {
  send_owed_abort(out);
  if (status_ == SdoStatus::pending && segment_due_) {
    send_segment(now, out);
    return;
  }
  if (status_ != SdoStatus::pending || now < deadline_) return;
  // Segments are not resent: a server that missed one has lost the toggle sequence.
  if (segments_ == Segments::none && result_.attempts <= options_.retries) {
    send_request(now, out);
    return;
  }
  result_.abort_code = sdo_abort::kTimeout;
  fail(CanopenErrc::sdo_timeout);
  finish_with_late_answers(result_.attempts);  // a slow server may answer every copy
  owe_abort(sdo_abort::kTimeout);
  send_owed_abort(out);
}

void SdoClient::acknowledge() noexcept {
  if (status_ != SdoStatus::pending) status_ = SdoStatus::idle;
}

}  // namespace autoshaper::can_io
