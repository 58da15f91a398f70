#include "store/MagnitudeHistogram.h"

#include <algorithm>
#include <limits>
#include <numeric>

namespace volcast::store {
namespace {
/// The smallest float whose bin is @p bin.
double binStart(uint32_t bin, int shift) {
    const uint32_t bits = bin << shift;
    float v;
    std::memcpy(&v, &bits, sizeof v);
    return double(v);
}
}  // namespace

void MagnitudeHistogram::merge(const MagnitudeHistogram& other) {
    for (size_t i = 0; i < mCounts.size(); ++i) mCounts[i] += other.mCounts[i];
}

int64_t MagnitudeHistogram::count() const {
    return std::accumulate(mCounts.begin(), mCounts.end(), int64_t(0));
}

double MagnitudeHistogram::percentile(double p) const {
    const int64_t n = count();
    if (n == 0) return 0;
    // The value of rank r = p / 100 (n - 1) among the sorted values, the bin's values taken as
    // spread evenly over it.
    const double rank = std::clamp(p, 0.0, 100.0) / 100.0 * double(n - 1);
    int64_t before = 0;
    for (uint32_t b = 0; b < uint32_t(BINS); ++b) {
        const int64_t c = mCounts[b];
        if (c == 0) continue;
        if (rank < double(before + c)) {
            const double f = (rank - double(before)) / double(c);  // in [0, 1)
            const double lo = binStart(b, SHIFT);
            const double hi =
                std::min(binStart(b + 1, SHIFT), double(std::numeric_limits<float>::max()));
            return b == 0 ? 0.0 : lo + f * (hi - lo);  // bin 0 is zeros and denormals
        }
        before += c;
    }
    return std::numeric_limits<float>::max();  // not reached: rank < n
}

std::vector<double> MagnitudeHistogram::percentiles() const {
    std::vector<double> out(101);
    for (int p = 0; p <= 100; ++p) out[size_t(p)] = percentile(p);
    return out;
}

}  // namespace volcast::store
