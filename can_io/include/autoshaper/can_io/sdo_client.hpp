// An SDO client for expedited and segmented transfers to one node, sans-IO: requests go into a FrameSink,
// replies come in through on_frame, time comes in through poll(now). One transfer is
// outstanding at a time; a timeout resends the request up to `retries` times, then aborts
// the transfer on the server (0x05040000) and fails. Segmented transfers (CiA 301 7.2.4.3.3:
// strings such as 0x1008..0x100A) move up to kSdoMaxBytes through a buffer the client owns;
// only their initiate request is resent. Nothing here allocates.
#pragma once

#include <chrono>
#include <array>
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <system_error>

#include "autoshaper/can_io/canopen.hpp"

namespace autoshaper::can_io {

struct SdoClientOptions {
  // Time to wait for a reply before resending the request. Real drives answer in tens to
  // hundreds of ms (and a busy one slower): a shorter timeout only makes resends and late
  // answers.
  std::chrono::nanoseconds timeout = std::chrono::milliseconds(500);
  // Resends after a timeout, before the transfer fails (0: one attempt only).
  unsigned retries = 2;
};

// The most bytes one segmented transfer moves (device names and versions are far shorter).
inline constexpr std::size_t kSdoMaxBytes = 256;

enum class SdoStatus : std::uint8_t { idle, pending, done, failed };

struct SdoResult {
  std::error_code error;  // CanopenErrc on failure, clear on success
  bool write = false;
  std::uint16_t index = 0;
  std::uint8_t subindex = 0;
  std::uint32_t value = 0;       // the value read (or written)
  std::uint8_t size = 0;         // bytes read (0: server did not indicate, value has 4 bytes)
  std::uint32_t abort_code = 0;  // for sdo_abort (from the server or sent by the client)
  unsigned attempts = 0;         // requests sent
  bool segmented = false;        // the server chose (or the client needed) a segmented transfer
  std::size_t length = 0;        // bytes moved: segmented transfers (data() has them)
  SdoMessage reply{};            // the offending reply, for wrong_object / unexpected_reply
};

// "node 3: SDO write 0x6060:00 = 0x8 aborted by the server: 0x06090030 (invalid value for
// parameter)", "node 3: SDO read 0x6061:00 timed out after 3 attempts of 50 ms", ...
std::string describe(const SdoResult& result, std::uint8_t node);

class SdoClient {
 public:
  explicit SdoClient(std::uint8_t node, SdoClientOptions options = {});

  std::uint8_t node() const { return node_; }
  const SdoClientOptions& options() const { return options_; }

  // Start a transfer. Return false (and leave everything as it was) when one is pending;
  // a finished result is discarded. `size` is 1, 2 or 4 (3 is valid CANopen too).
  bool read(std::uint16_t index, std::uint8_t subindex, std::chrono::nanoseconds now,
            FrameSink& out) noexcept;
  bool write(std::uint16_t index, std::uint8_t subindex, std::uint32_t value, std::uint8_t size,
             std::chrono::nanoseconds now, FrameSink& out) noexcept;

  // A write of any length up to kSdoMaxBytes: expedited for 1..4 bytes, segmented above. The
  // bytes are copied. False when a transfer is pending or the data is empty or too long.
  bool write_bytes(std::uint16_t index, std::uint8_t subindex, std::span<const std::uint8_t> data,
                   std::chrono::nanoseconds now, FrameSink& out) noexcept;
  // The bytes of the last finished upload (expedited or segmented), valid until the next
  // transfer starts; text() the same as characters (a VISIBLE_STRING such as 0x1008).
  std::span<const std::uint8_t> data() const noexcept { return {buffer_.data(), buffer_size_}; }
  std::string_view text() const noexcept {
    return {reinterpret_cast<const char*>(buffer_.data()), buffer_size_};
  }

  // Consumes the frame if it is an SDO reply from this node (COB-ID 0x580 + node) and returns
  // true; other frames are left alone (false). When a transfer was resent after a timeout, the
  // server may answer every copy: the answers after the first arrive late, possibly while the
  // next transfer is pending. Such a late answer (the previous transfer's object and reply
  // kind, at most one per resend) is counted as a stray reply instead of failing the new one.
  bool on_frame(const CanFrame& frame) noexcept;
  // Timeouts, retries, and aborts owed to the server.
  void poll(std::chrono::nanoseconds now, FrameSink& out) noexcept;

  SdoStatus status() const { return status_; }
  bool busy() const { return status_ == SdoStatus::pending; }
  const SdoResult& result() const { return result_; }
  // Back to idle after reading a result. The record of late answers owed by resent requests
  // is kept: they may still arrive during the next transfer.
  void acknowledge() noexcept;

  // Replies that arrived while no transfer was pending, and late answers to a request of the
  // previous transfer that was resent (see on_frame).
  std::uint64_t stray_replies() const { return stray_replies_; }

 private:
  bool start(bool write, std::uint16_t index, std::uint8_t subindex, std::uint32_t value,
             std::uint8_t size, std::chrono::nanoseconds now, FrameSink& out) noexcept;
  bool send_request(std::chrono::nanoseconds now, FrameSink& out) noexcept;
  void fail(CanopenErrc e) noexcept;
  void on_segment(const SdoMessage& m) noexcept;
  void send_segment(std::chrono::nanoseconds now, FrameSink& out) noexcept;
  void finish_with_late_answers(unsigned due) noexcept;

  std::uint8_t node_;
  SdoClientOptions options_;
  SdoStatus status_ = SdoStatus::idle;
  SdoResult result_;
  std::chrono::nanoseconds deadline_{0};
  void owe_abort(std::uint32_t code) noexcept;
  void send_owed_abort(FrameSink& out) noexcept;

  bool owe_abort_ = false;  // an abort to send to the server on the next poll
  CanFrame owed_abort_{};   // built when owed: it names the transfer it belongs to
  std::uint64_t stray_replies_ = 0;
  // The last transfer that finished after resends (done or timed out): its late answers are
  // still due. Noted when it finishes, so that acknowledge() does not forget it.
  struct LateAnswers {
    bool write = false;
    std::uint16_t index = 0;
    std::uint8_t subindex = 0;
    unsigned due = 0;  // answers still possible (attempts - 1)
  };
  LateAnswers late_{};
  // Segmented transfers: the phase after the initiate exchange, the toggle bit, the bytes.
  enum class Segments : std::uint8_t { none, upload, download };
  Segments segments_ = Segments::none;
  bool toggle_ = false;
  bool download_segmented_ = false;  // the pending write has more than 4 bytes
  bool segment_due_ = false;         // a segment request to send on the next poll
  std::size_t expected_size_ = 0;    // upload: size the server indicated (0: not indicated)
  std::size_t sent_ = 0;             // download: bytes sent so far
  std::array<std::uint8_t, kSdoMaxBytes> buffer_{};
  std::size_t buffer_size_ = 0;
};

}  // namespace autoshaper::can_io
