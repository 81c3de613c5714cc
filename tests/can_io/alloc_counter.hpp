// Counts heap allocations in the test binary (global operator new is replaced), so tests can
// assert that a real-time call allocates nothing.
#pragma once

#include <cstdint>

namespace autoshaper::can_io::testing {
std::uint64_t allocation_count() noexcept;
}
