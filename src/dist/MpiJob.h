#pragma once
/// @file MpiJob.h
/// MPI_COMM_WORLD as a Collective (only in builds with VOLCAST_MPI). MPI calls come from the
/// thread that made the MpiJob only (MPI_THREAD_FUNNELED): the converter's worker threads never
/// communicate.

#include "core/Collective.h"

namespace volcast {

class MpiJob final : public Collective {
public:
    /// Whether an MPI launcher (mpirun, mpiexec, srun) started this process, as its
    /// environment says: a volcast started on its own never initialises MPI.
    static bool launched();

    /// MPI_Init_thread; throws Error(Internal) when MPI cannot give funnelled threads.
    MpiJob(int& argc, char**& argv);
    /// MPI_Finalize.
    ~MpiJob() override;
    MpiJob(const MpiJob&) = delete;
    MpiJob& operator=(const MpiJob&) = delete;

    int rank() const override { return mRank; }
    int size() const override { return mSize; }
    std::vector<std::string> allGather(const std::string& bytes) override;
    void sum(std::vector<int64_t>& values) override;
    void min(std::vector<double>& values) override;
    void max(std::vector<double>& values) override;
    std::string broadcast(const std::string& bytes, int root) override;

    /// Ends every rank of the job now (MPI_Abort): for an error one rank cannot share.
    [[noreturn]] void abort(int code);

private:
    int mRank = 0, mSize = 1;
};

}  // namespace volcast
