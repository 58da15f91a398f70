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

namespace volcast {

/// One z-plane of a level, x fastest: not zero-filled on allocation (it is written whole).
using Plane = FloatBuffer;

class LevelBuilder {
public:
    /// @p next (may be null) receives this level's downsampled planes.
    LevelBuilder(const store::StoreManifest& manifest, int level, store::StoreWriter& writer,
                 GradientEstimator estimator, LevelBuilder* next, Progress* progress);

    /// Plane z = number of planes pushed so far; x fastest, dims[0] * dims[1] floats.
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
    std::deque<Plane> mPlanes;
    int64_t mFirstPlane = 0;         ///< z of mPlanes.front()
    int64_t mReceived = 0;
    int64_t mSlabStart = 0;          ///< first z of the slab being gathered
    std::vector<double> mPendingDown;  ///< 2x2 sums of an even plane awaiting its odd partner
};

}  // namespace volcast
