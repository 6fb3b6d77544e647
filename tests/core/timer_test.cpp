// Stopwatch (timer.hpp): elapsed wall-clock seconds, monotonic, restartable.
#include "tessera/core/timer.hpp"

#include <gtest/gtest.h>

#include <thread>

namespace tessera {

TEST(Stopwatch, CountsElapsedSecondsFromConstructionAndRestart) {
  using namespace std::chrono_literals;
  const Stopwatch older;
  Stopwatch w;
  const double first = w.seconds();
  EXPECT_GE(first, 0.0);
  std::this_thread::sleep_for(20ms);
  const double slept = w.seconds();
  EXPECT_GE(slept, 0.020) << "at least the time slept";
  EXPECT_GE(slept, first) << "monotonic";
  w.restart();
  // w restarted at least 20 ms after `older` started and is read first.
  const double since_restart = w.seconds();
  EXPECT_LE(since_restart + 0.020, older.seconds()) << "restart() starts again from now";
}

}  // namespace tessera
