// The event log: one JSON object per line, bounded (the oldest lines go first, counted).
#pragma once

#include <cstddef>
#include <cstdint>
#include <deque>
#include <mutex>
#include <nlohmann/json.hpp>
#include <string>

namespace autoshaper::plugin {

class EventLog {
 public:
  explicit EventLog(std::size_t capacity = 4096) : capacity_(capacity) {}

  void log(const nlohmann::json& event);
  // Moves whole lines (each ending in '\n') into buffer while they fit, NUL-terminated.
  // Returns false (and writes nothing) when not even the first line fits.
  bool take(char* buffer, std::size_t size, std::size_t* written);
  std::uint64_t dropped() const;
  std::size_t pending() const;

 private:
  mutable std::mutex mutex_;
  std::deque<std::string> lines_;
  std::size_t capacity_;
  std::uint64_t dropped_ = 0;
};

}  // namespace autoshaper::plugin
