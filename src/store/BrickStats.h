#pragma once
/// @file BrickStats.h
/// Per-brick value statistics, the converter's hottest reduction.

#include <cstddef>

namespace volcast::store {

struct BrickStats {
    float densityMin = 0, densityMax = 0;
    float gradientMagnitudeMin = 0, gradientMagnitudeMax = 0;
    bool anyDensityNotBackground = false;
    bool anyGradientNonZero = false;
};

/// Min/max of @p density and @p gradientMagnitude (@p n > 0 voxels each, all finite: the
/// converter's NaN policy and saturated gradients guarantee it) and whether any density
/// differs from @p background or any gradient magnitude is non-zero.
BrickStats computeBrickStats(const float* density, const float* gradientMagnitude, size_t n,
                             float background);

}  // namespace volcast::store
