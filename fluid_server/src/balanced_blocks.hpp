// Static block split with stealing at the end, for the sweep (stream_collide_aa).
//
// Each thread owns the contiguous range of blocks a static schedule gives it and works through
// it from the front, so the memory streams stay those of schedule(static). A thread that has
// finished its own range takes blocks from the back of the others'. On this project's 2-core
// machine the fluid server shares the cores with the DEM server and the coordinator, which run
// during the sweep (loads first, README): with a plain static split the thread they displace
// finishes last and the other waits at the barrier; here it takes over the displaced thread's
// last blocks. (A dynamic schedule, which also balances, interleaves the threads' blocks and made
// the particle-free duct sweep 10 % slower, bench/RESULTS.md.) Which thread does a block does
// not change its results: the blocks are independent.
#pragma once

#include <omp.h>

#include <atomic>
#include <cstdint>

namespace fluid {

// Calls body(b) exactly once for every b in [0, blocks), on `threads` OpenMP threads.
template <class Body>
void for_each_block_balanced(std::int64_t blocks, int threads, const Body& body) {
  constexpr int kMaxThreads = 256;
  if (threads <= 1 || threads > kMaxThreads || blocks < 2 * threads) {
#pragma omp parallel for schedule(static) num_threads(threads)
    for (std::int64_t b = 0; b < blocks; ++b) body(b);
    return;
  }
  // Range of thread t: [front, back) packed as back << 32 | front; claimed by compare-exchange
  // from the front (the owner) or the back (a thief), so a block is taken once.
  struct alignas(64) Range {
    std::atomic<std::uint64_t> bounds;
  };
  Range range[kMaxThreads];
#pragma omp parallel num_threads(threads)
  {
    const int nt = omp_get_num_threads(), t = omp_get_thread_num();
#pragma omp single
    {
      for (int i = 0; i < nt; ++i) {
        const std::uint64_t b0 = static_cast<std::uint64_t>(blocks * i / nt);
        const std::uint64_t b1 = static_cast<std::uint64_t>(blocks * (i + 1) / nt);
        range[i].bounds.store(b1 << 32 | b0, std::memory_order_relaxed);
      }
    }  // implicit barrier: every range is set before any is claimed
    auto claim = [&](int owner, bool from_front, std::int64_t& b) {
      std::uint64_t v = range[owner].bounds.load(std::memory_order_relaxed);
      for (;;) {
        const std::uint64_t front = v & 0xffffffffu, back = v >> 32;
        if (front >= back) return false;
        const std::uint64_t next = from_front ? (back << 32 | (front + 1)) : ((back - 1) << 32 | front);
        if (range[owner].bounds.compare_exchange_weak(v, next, std::memory_order_relaxed)) {
          b = static_cast<std::int64_t>(from_front ? front : back - 1);
          return true;
        }
      }
    };
    std::int64_t b;
    while (claim(t, true, b)) body(b);
    for (int k = 1; k < nt; ++k) {
      const int victim = (t + k) % nt;
      while (claim(victim, false, b)) body(b);
    }
  }
}

}  // namespace fluid
