// Heap allocations counted by the shared test counter (tests/support), all threads.
#pragma once

#include <cstdint>

#include "allocation_counter.hpp"

namespace autoshaper::can_io::testing {
inline std::uint64_t allocation_count() noexcept { return autoshaper::testing::allocations_total(); }
}  // namespace autoshaper::can_io::testing
