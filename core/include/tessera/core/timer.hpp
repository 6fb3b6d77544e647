// Stopwatch: wall-clock time since construction (or the last restart), on
// the steady clock, in seconds as a double. For summaries and benchmarks.
#pragma once

#include <chrono>

namespace tessera {

class Stopwatch {
 public:
  Stopwatch() : start_(std::chrono::steady_clock::now()) {}
  double seconds() const { return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count(); }
  void restart() { start_ = std::chrono::steady_clock::now(); }

 private:
  std::chrono::steady_clock::time_point start_;
};

}  // namespace tessera
