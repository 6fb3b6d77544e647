// libtessera-mpi.so: the MpiSession of apps/mpi_session.hpp over MPI_COMM_WORLD.
#include <mpi.h>

#include <cstdlib>
#include <string>

#include "mpi_session.hpp"
#include "tessera/core/error.hpp"

namespace tessera::app {
namespace {

std::string mpi_message(int code) {
  char text[MPI_MAX_ERROR_STRING];
  int length = 0;
  MPI_Error_string(code, text, &length);
  return std::string(text, std::size_t(length));
}

void check(int code, const char* what) {
  if (code != MPI_SUCCESS) throw Error(std::string("MPI: ") + what + ": " + mpi_message(code));
}

class Session final : public MpiSession {
 public:
  // Counters for this many groups of items (a run shares out four).
  static constexpr int kGroups = 16;

  Session() {
    int provided = 0;
    check(MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    check(MPI_Comm_rank(MPI_COMM_WORLD, &rank_), "MPI_Comm_rank");
    check(MPI_Comm_size(MPI_COMM_WORLD, &size_), "MPI_Comm_size");
    const MPI_Aint bytes = rank_ == 0 ? MPI_Aint(kGroups * sizeof(int)) : 0;
    check(MPI_Win_allocate(bytes, sizeof(int), MPI_INFO_NULL, MPI_COMM_WORLD, &counters_, &window_), "MPI_Win_allocate");
    if (rank_ == 0) {
      check(MPI_Win_lock(MPI_LOCK_EXCLUSIVE, 0, 0, window_), "MPI_Win_lock");
      for (int g = 0; g < kGroups; ++g) counters_[g] = 0;
      check(MPI_Win_unlock(0, window_), "MPI_Win_unlock");
    }
    check(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier");
  }
  ~Session() override {
    MPI_Win_free(&window_);
    MPI_Finalize();
  }

  int rank() const override { return rank_; }
  int size() const override { return size_; }
  int claim(int group, int count) override {
    if (group < 0 || group >= kGroups) throw InternalError("MpiSession::claim: group " + std::to_string(group));
    const int one = 1;
    int got = 0;
    check(MPI_Win_lock(MPI_LOCK_SHARED, 0, 0, window_), "MPI_Win_lock");
    check(MPI_Fetch_and_op(&one, &got, MPI_INT, 0, MPI_Aint(group), MPI_SUM, window_), "MPI_Fetch_and_op");
    check(MPI_Win_unlock(0, window_), "MPI_Win_unlock");
    return got < count ? got : -1;
  }
  void barrier() override { check(MPI_Barrier(MPI_COMM_WORLD), "MPI_Barrier"); }
  long sum(long value) override {
    long total = 0;
    check(MPI_Allreduce(&value, &total, 1, MPI_LONG, MPI_SUM, MPI_COMM_WORLD), "MPI_Allreduce");
    return total;
  }
  [[noreturn]] void abort(int status) override {
    MPI_Abort(MPI_COMM_WORLD, status);
    std::_Exit(status);
  }

 private:
  int rank_ = 0, size_ = 1;
  int* counters_ = nullptr;  // kGroups counters, on rank 0 only
  MPI_Win window_ = MPI_WIN_NULL;
};

}  // namespace
}  // namespace tessera::app

extern "C" tessera::app::MpiSession* tessera_mpi_start() { return new tessera::app::Session(); }
