#pragma once
/// @file MagnitudeHistogram.h
/// Percentiles of non-negative values of unknown range (gradient magnitudes) in one pass and
/// bounded memory: values are binned by the top bits of their float32 pattern (8 exponent
/// bits and 3 mantissa bits), so bins are 1/8 octave wide over all of float's range, need no
/// range in advance and merge by adding counts. A percentile is interpolated linearly within
/// its bin, so it lies within one bin (9%) of the value of its rank rounded down (where the
/// values leave gaps, the exact interpolated percentile may lie between bins far apart).

#include <array>
#include <cstdint>
#include <cstring>
#include <vector>

namespace volcast::store {

class MagnitudeHistogram {
public:
    /// Counts @p v (finite; its sign is ignored, so -0 counts as 0).
    void add(float v) {
        uint32_t bits;
        std::memcpy(&bits, &v, sizeof bits);
        ++mCounts[(bits & 0x7FFFFFFFu) >> SHIFT];
    }
    void merge(const MagnitudeHistogram& other);
    int64_t count() const;
    /// The @p p-th percentile (p in [0, 100]) of the counted values; 0 when none were counted.
    double percentile(double p) const;
    /// Percentiles 0, 1, ..., 100.
    std::vector<double> percentiles() const;

    static constexpr int SHIFT = 20;  // keeps the exponent and 3 mantissa bits
    static constexpr int BINS = 1 << (31 - SHIFT);
    /// The counts by bin (to send them to another process, which merges them).
    std::array<int64_t, BINS>& counts() { return mCounts; }

private:
    std::array<int64_t, BINS> mCounts{};
};

}  // namespace volcast::store
