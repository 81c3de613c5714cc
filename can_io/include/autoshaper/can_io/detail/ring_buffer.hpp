// A fixed-capacity FIFO: storage is allocated once in the constructor; push and pop never
// allocate. Not synchronised: the owner locks or keeps it to one thread.
#pragma once

#include <cassert>
#include <cstddef>
#include <utility>
#include <vector>

namespace autoshaper::can_io::detail {

template <typename T>
class RingBuffer {
 public:
  explicit RingBuffer(std::size_t capacity) : slots_(capacity) {}

  std::size_t capacity() const noexcept { return slots_.size(); }
  std::size_t size() const noexcept { return size_; }
  bool empty() const noexcept { return size_ == 0; }
  bool full() const noexcept { return size_ == slots_.size(); }

  bool push(const T& value) noexcept {
    if (full()) return false;
    slots_[(head_ + size_) % slots_.size()] = value;
    ++size_;
    return true;
  }

  T& front() noexcept {
    assert(!empty());
    return slots_[head_];
  }

  void pop() noexcept {
    assert(!empty());
    head_ = (head_ + 1) % slots_.size();
    --size_;
  }

  void clear() noexcept {
    head_ = 0;
    size_ = 0;
  }

 private:
  std::vector<T> slots_;
  std::size_t head_ = 0;
  std::size_t size_ = 0;
};

}  // namespace autoshaper::can_io::detail
