// `mpirun -np N tessera run ...`: the MPI side of a shared run
// (stereo/pipeline.hpp, PipelineShare), in its own library.
//
// libtessera-mpi.so (apps/mpi_plugin.cpp, built when CMake finds MPI and
// TESSERA_WITH_MPI is on) links MPI; nothing else does, so a one-process run
// never loads MPI. `tessera run` calls start_mpi_if_launched(): when the
// environment says an MPI launcher started this process (Open MPI's
// OMPI_COMM_WORLD_SIZE, MPICH / Intel MPI's PMI_SIZE, PMIx's PMIX_SIZE),
// the library is loaded from beside the GDAL library (the one calling it) and
// MPI initialised; otherwise it returns null.
//
// The session over MPI_COMM_WORLD:
//   claim(group, count)  the next unclaimed item of a group: one counter per
//                        group on rank 0, incremented with MPI_Fetch_and_op
//                        (passive-target one-sided communication: rank 0
//                        works on its own items meanwhile), so items go out
//                        dynamically, each to exactly one rank;
//   barrier()            MPI_Barrier;
//   sum(x)               MPI_Allreduce of a count;
//   abort(status)        MPI_Abort: every rank of the job stops.
// Destroying the session finalises MPI. Only the thread that started it
// calls it (MPI_THREAD_FUNNELED; the engine's worker threads never do).
//
// Failure modes: launched by MPI but built without the library: tessera::Error
// saying so (N independent copies of one run on one folder would collide);
// the library present but MPI failing to start: Error with MPI's message.
#pragma once

#include <memory>

namespace tessera::app {

class MpiSession {
 public:
  virtual ~MpiSession() = default;
  virtual int rank() const = 0;
  virtual int size() const = 0;
  virtual int claim(int group, int count) = 0;  // -1 when the group's count items are all claimed
  virtual void barrier() = 0;
  virtual long sum(long value) = 0;
  [[noreturn]] virtual void abort(int status) = 0;
};

// The session when an MPI launcher started this process, else null.
std::unique_ptr<MpiSession> start_mpi_if_launched();

}  // namespace tessera::app

// The library's entry point (apps/mpi_plugin.cpp): MPI_Init and the session.
extern "C" tessera::app::MpiSession* tessera_mpi_start();
