#pragma once
/// @file Histogram2D.h
/// The joint histogram of density and gradient magnitude of one level: what a 2D transfer
/// function editor draws under its widgets (Kniss et al.), and what the viewer's 2D TF panel
/// shows. With a gradient-magnitude channel (stored, or derived from stored gradients) it reads
/// one brick at a time; otherwise it reads the level whole and computes the magnitude as the
/// converter did, so it is meant for levels of a few M voxels (the viewer takes the finest of at
/// most 4 M).

#include "store/StoreReader.h"

namespace volcast::store {

struct Histogram2D {
    std::array<double, 2> valueRange{0, 1}, gradientRange{0, 1};  ///< bins cover these
    int binsValue = 0, binsGradient = 0;
    std::vector<int64_t> counts;  ///< binsValue * binsGradient, value fastest
    int64_t at(int valueBin, int gradientBin) const {
        return counts[size_t(gradientBin) * size_t(binsValue) + size_t(valueBin)];
    }
};

/// Histogram of (density, |gradient|) over every voxel of @p level, with equal-width bins over
/// the manifest's value range and [0, the level's largest gradient magnitude]. Empty bricks
/// (background, zero gradient) are counted without being read. Throws Error(Usage) for bins
/// outside 1..4096 or a level the store lacks; read errors propagate (they name the brick).
Histogram2D histogram2D(StoreReader& reader, int level, int binsValue, int binsGradient);

}  // namespace volcast::store
