#include "autoshaper/plugin/event_log.hpp"

#include <cstring>

namespace autoshaper::plugin {

void EventLog::log(const nlohmann::json& event) {
  std::string line = event.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  line += '\n';
  std::lock_guard lock(mutex_);
  if (lines_.size() >= capacity_) {
    lines_.pop_front();
    ++dropped_;
  }
  lines_.push_back(std::move(line));
}

bool EventLog::take(char* buffer, std::size_t size, std::size_t* written) {
  std::lock_guard lock(mutex_);
  std::size_t used = 0;
  while (!lines_.empty() && used + lines_.front().size() + 1 <= size) {
    std::memcpy(buffer + used, lines_.front().data(), lines_.front().size());
    used += lines_.front().size();
    lines_.pop_front();
  }
  if (size > 0) buffer[used] = '\0';
  if (written) *written = used;
  return used > 0 || lines_.empty();
}

std::uint64_t EventLog::dropped() const {
  std::lock_guard lock(mutex_);
  return dropped_;
}

std::size_t EventLog::pending() const {
  std::lock_guard lock(mutex_);
  return lines_.size();
}

}  // namespace autoshaper::plugin
