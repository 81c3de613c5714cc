#include "allocation_counter.hpp"

#include <atomic>
#include <cstdlib>
#include <new>

// GCC flags free() in a replaced operator delete as mismatched with operator new: it is ours.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

namespace {
thread_local std::size_t g_allocations = 0;
std::atomic<std::size_t> g_total{0};

void count() noexcept {
  ++g_allocations;
  g_total.fetch_add(1, std::memory_order_relaxed);
}

void* counted_alloc(std::size_t size) {
  count();
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
}  // namespace

namespace autoshaper::testing {
std::size_t allocations_on_this_thread() noexcept { return g_allocations; }
std::size_t allocations_total() noexcept { return g_total.load(std::memory_order_relaxed); }
}  // namespace autoshaper::testing

void* operator new(std::size_t size) { return counted_alloc(size); }
void* operator new[](std::size_t size) { return counted_alloc(size); }
void* operator new(std::size_t size, const std::nothrow_t&) noexcept {
  count();
  return std::malloc(size == 0 ? 1 : size);
}
void* operator new[](std::size_t size, const std::nothrow_t&) noexcept {
  count();
  return std::malloc(size == 0 ? 1 : size);
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
