// Stopwatch, and the process's memory: the wall-clock time of a step, for the timings that summaries
// report (DESIGN.md section 3: "returns a summary (counts, residuals,
// timings)").
//
// Starts on construction; seconds() is the time elapsed since then (or since
// the last restart()), as a double, read from std::chrono::steady_clock:
// monotonic, so a clock adjustment never makes a step take negative time.
// Wall-clock, not CPU time: a step waiting on I/O or on other processes
// counts. Cheap enough (one clock read) to time every tile; never throws.
// Tests: tests/core/timer_test.cpp.
#pragma once

#include <chrono>
#include <string>

namespace tessera {

class Stopwatch {
 public:
  using Clock = std::chrono::steady_clock;

  Stopwatch() : start_(Clock::now()) {}

  // Seconds since construction or the last restart().
  double seconds() const { return std::chrono::duration<double>(Clock::now() - start_).count(); }
  // Starts again from now.
  void restart() { start_ = Clock::now(); }

 private:
  Clock::time_point start_;
};

// The process's peak resident set (getrusage ru_maxrss) and its resident
// set now (/proc/self/statm; 0 where there is none), in MiB: what a job's
// summary reports beside its budget. Read-only: no side effects.
double peak_rss_mib();
double current_rss_mib();

// Hands the heap memory freed so far back to the system (glibc malloc_trim):
// glibc keeps freed memory resident, and a step that follows a large one
// would otherwise run on top of it. Costs a walk of the heap: call it
// between steps, not per tile.
void release_freed_memory();

// The current time in UTC as ISO 8601 to the second ("2026-12-18T13:20:05Z"),
// for logs and manifests.
std::string utc_timestamp();

}  // namespace tessera
