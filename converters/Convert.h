#pragma once
/// @file Convert.h
/// volcast convert: a VolumeSource into a brick store, in bounded memory.

#include "classify/Gradient.h"
#include "converters/VolumeSource.h"
#include "core/Collective.h"
#include "core/Progress.h"
#include "store/Manifest.h"
#include "store/StoreSchema.h"

#include <filesystem>
#include <optional>

namespace volcast {

/// What to do with NaN and +-Inf voxels (only float inputs can hold them).
enum class NanPolicy {
    Error,       ///< stop with an error naming the file and the first such voxel (default)
    Background,  ///< replace them by the background value (0 when none), count and warn
};

struct ConvertOptions {
    GradientEstimator estimator = GradientEstimator::Cd6;
    bool storeGradient = false;      ///< also store the gradient vectors (Vec3f channel)
    int brickSize = 32;
    store::Index3 chunkBricks{4, 4, 1};
    bool pyramid = true;
    /// Density that marks inactive voxels (exact match: lossless). Unset = dense store.
    /// Callers pass the source's backgroundHint when the user gave no --background.
    std::optional<double> background = 0.0;
    /// Sparsity by range, lossy on purpose: source values in [lo, hi] (lo may be -infinity) are
    /// stored as the background value, which must be set (and, for integer sources, be a value
    /// of the source type). Real air is noise around a value, never one value.
    std::optional<std::array<double, 2>> backgroundRange;
    NanPolicy nanPolicy = NanPolicy::Error;
    bool force = false;              ///< replace an existing output
    std::string compression = "blosc";  ///< chunk files: blosc (fast), zip (smaller), none
    /// The store format to write: store::FORMAT_VERSION, or 1 for readers that predate
    /// version 2 (it adds a gradient-magnitude grid to every non-empty brick).
    int formatVersion = store::FORMAT_VERSION;
    /// Bytes of planes the conversion may hold at once; 0: defaultConvertBudget().
    int64_t hostBudget = 0;
    /// Told the fraction of the voxels written (of every level), ending with 1 on success.
    /// An exception it throws ends the conversion (nothing is left behind).
    ProgressCallback progress;
};

/// Half of this machine's memory: the planes a conversion holds are its only large buffers.
int64_t defaultConvertBudget();

struct ConvertSummary {
    int64_t voxels = 0;              ///< level-0 voxels
    double seconds = 0;
    double activeFraction = 0;       ///< of level 0
    int64_t bytesWritten = 0;
    int64_t peakRssBytes = 0;
    int levels = 0;
    int64_t nanVoxelsReplaced = 0;
    int64_t backgroundRangeVoxels = 0;  ///< voxels in backgroundRange stored as the background
    bool densityExactInFloat = true;  ///< false for int32/uint32/float64 sources
    std::array<double, 2> valueRange{0, 0};
    double fileWriteCpuSeconds = 0;   ///< StoreWriter::fileWriteCpuSeconds(): a lower bound
    /// What each rank of a split conversion did (empty without a job).
    struct Rank {
        double seconds = 0;        ///< from start to its last chunk
        int64_t chunks = 0;        ///< chunks it built, over all levels
        int64_t voxels = 0;        ///< the voxels of those chunks
        int64_t planesRead = 0;    ///< planes it read: of the source, then of lower levels
        int64_t bytesRead = 0;     ///< bytes of those planes (as float32)
        int64_t bytesWritten = 0;  ///< bytes of the files it wrote
        int64_t peakRssBytes = 0;
    };
    std::vector<Rank> ranks;
};

/// A range that would make a dense-looking store sparse: the histogram's dominant peak of low
/// values (the air of a CT, the background of an MR), up to where it falls to a twentieth.
struct BackgroundSuggestion {
    double below = 0;             ///< values up to this one
    double inactiveFraction = 0;  ///< of all voxels, that the range would make inactive
};

/// What to suggest after a conversion that left more than 90% of @p m's level-0 voxels active
/// without a background range: the histogram's highest bin when it lies in the lowest quarter
/// of the values, up to where the counts fall below a twentieth of it, when that holds at least
/// a tenth of the voxels; else nothing.
std::optional<BackgroundSuggestion> suggestBackgroundRange(const store::StoreManifest& m);

/// Converts @p source into a new store at @p output. The store is built under a temporary
/// name and renamed on success; on any error (or SIGINT) nothing is left behind.
///
/// Split across the ranks of @p job (any but soloCollective(), each rank with its own @p source of
/// the same input, and
/// @p output on a file system they share), each rank builds an equal share of every level's
/// chunks: level 0 from the planes its chunks need (read by itself, halos included), each
/// further level from the level below as written, after every rank finished it. Rank 0
/// gathers the statistics and writes the manifest and summary last. The store is the one a
/// single process writes: the same manifest and the same voxels in every chunk. A failure on
/// any rank fails every rank with its message (Collective::agree) and leaves nothing behind.
/// Rank 0's summary covers the whole store and lists every rank; the others' list their own.
ConvertSummary convertToStore(VolumeSource& source, const std::filesystem::path& output,
                              const ConvertOptions& options, Collective& job = soloCollective());

}  // namespace volcast
