#pragma once
/// @file Pipeline.h
/// The bricking pipeline: z-planes in, chunk files out, one level feeding the next.
///
/// Each level keeps only the planes of one chunk slab plus a halo on either side as deep as
/// the gradient stencil reaches (one plane, three for the adaptive estimator), so memory is set by the slab (chunkBricks[2] *
/// brickSize planes of the level), never by the number of planes. As planes arrive they are
/// also box-filtered 2x2x2 into the next level's planes, which that level bricks the same way.

#include "classify/Gradient.h"
#include "core/Buffer.h"
#include "core/Progress.h"
#include "store/StoreWriter.h"

#include <deque>
#include <limits>
#include <optional>

namespace volcast {

/// One z-plane of a level, x fastest: not zero-filled on allocation (it is written whole).
using Plane = FloatBuffer;

/// The pyramid's filter: planes of a level in, from an even z on, the next level's planes out,
/// each the 2x2x2 box mean of its voxels (summed in double; the last column, row and plane
/// replicated where a size is odd).
class Downsampler {
public:
    explicit Downsampler(const std::array<int64_t, 3>& dims) : mDims(dims) {}
    /// The next plane (dims[0] * dims[1] floats); returns a finished plane of the next level
    /// after every second one.
    std::optional<Plane> push(const Plane& plane);
    /// The last plane of the next level when an odd number of planes was pushed.
    std::optional<Plane> finish();

private:
    std::array<int64_t, 3> mDims;
    int64_t mReceived = 0;
    std::vector<double> mPending;  ///< 2x2 sums of an even plane awaiting its odd partner
};

/// The part of a level one process builds: the chunks whose index (x fastest, then y, z) lies
/// in [firstChunk, endChunk). Its planes start at firstPlane() and end at endPlane().
struct LevelShare {
    int64_t firstChunk = 0;
    int64_t endChunk = std::numeric_limits<int64_t>::max();
};

class LevelBuilder {
public:
    /// @p next (may be null) receives this level's downsampled planes (a whole level only).
    LevelBuilder(const store::StoreManifest& manifest, int level, store::StoreWriter& writer,
                 GradientEstimator estimator, LevelBuilder* next, Progress* progress,
                 LevelShare share = {});

    /// The first and one past the last plane the share needs: its slabs and their halos.
    int64_t firstPlane() const { return mStartPlane; }
    int64_t endPlane() const { return mEndPlane; }
    /// Plane z = firstPlane() + number of planes pushed so far; x fastest, dims[0] * dims[1].
    void push(Plane&& plane);
    /// Flushes the last slab (and the next level's). Call once after the last plane.
    void finish();

private:
    void processSlab();
    const Plane& plane(int64_t z) const;

    const store::StoreManifest& mManifest;
    const store::LevelInfo& mLevel;
    store::StoreWriter& mWriter;
    GradientEstimator mEstimator;
    LevelBuilder* mNext;
    Progress* mProgress;
    int64_t mSlabPlanes;             ///< planes per chunk slab
    int64_t mHalo;                   ///< planes the gradient stencil reaches beyond the slab
    double mNoiseSigma;              ///< this level's noise level (adaptive estimator)
    LevelShare mShare;
    std::deque<Plane> mPlanes;
    int64_t mStartPlane = 0;         ///< the share's first plane
    int64_t mFirstPlane = 0;         ///< z of mPlanes.front()
    int64_t mEndPlane = 0;
    int64_t mReceived = 0;           ///< z of the next plane pushed
    int64_t mSlabStart = 0;          ///< first z of the slab being gathered
    int64_t mSlabEnd = 0;            ///< z where the share's last slab ends
    Downsampler mDown;
};

}  // namespace volcast
