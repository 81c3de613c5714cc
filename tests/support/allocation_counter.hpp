// Counts heap allocations (per thread, and in total), by replacing the global operator new of
// the test binary that links autoshaper::test_allocation_counter.
#pragma once

#include <cstddef>

namespace autoshaper::testing {

// Allocations made by the calling thread since the program started.
std::size_t allocations_on_this_thread() noexcept;
// Allocations made by all threads since the program started.
std::size_t allocations_total() noexcept;

class AllocationScope {
 public:
  AllocationScope() noexcept : start_(allocations_on_this_thread()) {}
  std::size_t count() const noexcept { return allocations_on_this_thread() - start_; }

 private:
  std::size_t start_;
};

}  // namespace autoshaper::testing
