#include "dist/MpiJob.h"

#include "core/Error.h"

#include <mpi.h>

#include <climits>
#include <cstdlib>

namespace volcast {
namespace {

/// MPI counts are ints: the level exports and messages sent are far below 2 GiB.
int count(size_t n) {
    if (n > size_t(INT_MAX))
        fail(ErrorCategory::Internal, "an MPI message of ", n, " bytes (at most 2 GiB)");
    return int(n);
}

void check(int rc, const char* what) {
    if (rc != MPI_SUCCESS) {
        char text[MPI_MAX_ERROR_STRING];
        int length = 0;
        MPI_Error_string(rc, text, &length);
        fail(ErrorCategory::Internal, what, " failed: ", std::string(text, size_t(length)));
    }
}

}  // namespace

bool MpiJob::launched() {
    // Open MPI's mpirun, PMIx (Open MPI 4+, srun --mpi=pmix) and PMI (MPICH's hydra, srun
    // --mpi=pmi2) each say so.
    for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
        if (std::getenv(v)) return true;
    return false;
}

MpiJob::MpiJob(int& argc, char**& argv) {
    int provided = 0;
    check(MPI_Init_thread(&argc, &argv, MPI_THREAD_FUNNELED, &provided), "MPI_Init_thread");
    MPI_Comm_rank(MPI_COMM_WORLD, &mRank);
    MPI_Comm_size(MPI_COMM_WORLD, &mSize);
    // Errors come back as codes (check() turns them into Errors) instead of ending the job.
    MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
    if (provided < MPI_THREAD_FUNNELED) {
        MPI_Finalize();
        fail(ErrorCategory::Internal, "this MPI library gives no MPI_THREAD_FUNNELED support");
    }
}

MpiJob::~MpiJob() {
    MPI_Finalize();
}

std::vector<std::string> MpiJob::allGather(const std::string& bytes) {
    int mine = count(bytes.size());
    std::vector<int> sizes(static_cast<size_t>(mSize));
    check(MPI_Allgather(&mine, 1, MPI_INT, sizes.data(), 1, MPI_INT, MPI_COMM_WORLD),
          "MPI_Allgather");
    std::vector<int> offsets(static_cast<size_t>(mSize));
    size_t total = 0;
    for (size_t r = 0; r < sizes.size(); ++r) {
        offsets[r] = count(total);
        total += size_t(sizes[r]);
    }
    std::string all(total, '\0');
    check(MPI_Allgatherv(bytes.data(), mine, MPI_BYTE, all.data(), sizes.data(), offsets.data(),
                         MPI_BYTE, MPI_COMM_WORLD),
          "MPI_Allgatherv");
    std::vector<std::string> out;
    for (size_t r = 0; r < sizes.size(); ++r)
        out.push_back(all.substr(size_t(offsets[r]), size_t(sizes[r])));
    return out;
}

void MpiJob::sum(std::vector<int64_t>& values) {
    check(MPI_Allreduce(MPI_IN_PLACE, values.data(), count(values.size()), MPI_INT64_T, MPI_SUM,
                        MPI_COMM_WORLD),
          "MPI_Allreduce");
}

void MpiJob::min(std::vector<double>& values) {
    check(MPI_Allreduce(MPI_IN_PLACE, values.data(), count(values.size()), MPI_DOUBLE, MPI_MIN,
                        MPI_COMM_WORLD),
          "MPI_Allreduce");
}

void MpiJob::max(std::vector<double>& values) {
    check(MPI_Allreduce(MPI_IN_PLACE, values.data(), count(values.size()), MPI_DOUBLE, MPI_MAX,
                        MPI_COMM_WORLD),
          "MPI_Allreduce");
}

std::string MpiJob::broadcast(const std::string& bytes, int root) {
    int64_t n = int64_t(bytes.size());
    check(MPI_Bcast(&n, 1, MPI_INT64_T, root, MPI_COMM_WORLD), "MPI_Bcast");
    std::string out = mRank == root ? bytes : std::string(size_t(n), '\0');
    check(MPI_Bcast(out.data(), count(out.size()), MPI_BYTE, root, MPI_COMM_WORLD), "MPI_Bcast");
    return out;
}

void MpiJob::abort(int code) {
    MPI_Abort(MPI_COMM_WORLD, code);
    std::_Exit(code);
}

}  // namespace volcast
