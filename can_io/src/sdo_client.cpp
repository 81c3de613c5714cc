#include "autoshaper/can_io/sdo_client.hpp"

#include <fmt/format.h>

#include <cassert>

namespace autoshaper::can_io {

std::string describe(const SdoResult& r, std::uint8_t node) {
  const std::string op =
      r.write ? fmt::format("SDO write 0x{:04X}:{:02X} = 0x{:X}", r.index, r.subindex, r.value)
              : fmt::format("SDO read 0x{:04X}:{:02X}", r.index, r.subindex);
  if (!r.error) {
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

bool SdoClient::start(bool write, std::uint16_t index, std::uint8_t subindex, std::uint32_t value,
                      std::uint8_t size, std::chrono::nanoseconds now, FrameSink& out) noexcept {
  if (status_ == SdoStatus::pending) return false;
  send_owed_abort(out);  // before the new request: the abort names the old transfer
  // late_ survives acknowledge() and the start of this transfer: it was noted when the
  // previous one finished (finish()), whatever the caller did with the result since.
  result_ = SdoResult{};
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
  const CanFrame f = result_.write
                         ? encode_sdo_download_request(node_, result_.index, result_.subindex,
                                                       result_.value, result_.size)
                         : encode_sdo_upload_request(node_, result_.index, result_.subindex);
  ++result_.attempts;
  deadline_ = now + options_.timeout;
  // A refused frame is treated like a lost one: the timeout resends it.
  return out.push(f);
}

void SdoClient::fail(CanopenErrc e) noexcept {
  result_.error = make_error_code(e);
  status_ = SdoStatus::failed;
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
    status_ = SdoStatus::done;
    finish_with_late_answers(result_.attempts - 1);
    return true;
  }
  switch (m.kind) {
    case SdoKind::upload_reply:
      result_.value = m.value;
      result_.size = m.size;
      status_ = SdoStatus::done;
      finish_with_late_answers(result_.attempts - 1);
      return true;
    case SdoKind::upload_segmented:
      fail(CanopenErrc::sdo_not_expedited);
      owe_abort(
          sdo_abort::kInvalidCommand);  // the server is waiting for segment requests: release it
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
  if (status_ != SdoStatus::pending || now < deadline_) return;
  if (result_.attempts <= options_.retries) {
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
