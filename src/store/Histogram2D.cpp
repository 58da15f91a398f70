#include "store/Histogram2D.h"

#include "classify/Gradient.h"
#include "core/Error.h"

#include <algorithm>
#include <cmath>

namespace volcast::store {
namespace {

int bin(double x, const std::array<double, 2>& r, int n) {
    const double w = r[1] - r[0];
    if (!(w > 0)) return 0;
    return std::clamp(int(std::floor((x - r[0]) / w * n)), 0, n - 1);
}

void count(Histogram2D& h, double density, double magnitude, int64_t n = 1) {
    h.counts[size_t(bin(magnitude, h.gradientRange, h.binsGradient)) * size_t(h.binsValue) +
             size_t(bin(density, h.valueRange, h.binsValue))] += n;
}

/// A brick at a time, with the magnitude the store reads (stored, or derived from the stored
/// gradient).
void countBricks(Histogram2D& h, StoreReader& reader, int level) {
    const StoreManifest& m = reader.manifest();
    const LevelLayout& L = m.levels[size_t(level)].layout;
    std::vector<float> density, magnitude;
    for (int64_t z = 0; z < L.bricks[2]; ++z)
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x) {
                const Index3 b{x, y, z};
                const Index3 e = brickExtent(L, m.brickSize, b);
                if (reader.brickSummary(level, b).empty) {
                    count(h, m.background.value_or(0.0), 0, e[0] * e[1] * e[2]);
                    continue;
                }
                reader.readBrick(level, Channel::Density, b, density);
                reader.readBrick(level, Channel::GradientMagnitude, b, magnitude);
                for (size_t i = 0; i < density.size(); ++i) count(h, density[i], magnitude[i]);
            }
}

/// The whole level at once, with the magnitude computed as the converter did: the store's
/// estimator at the level's own spacing (and, adaptive, its noise level at that level).
void countLevel(Histogram2D& h, StoreReader& reader, int level) {
    const StoreManifest& m = reader.manifest();
    const LevelInfo& info = m.levels[size_t(level)];
    const std::vector<float> density = reader.readLevel(level, Channel::Density);
    const Index3 d = info.layout.dims;
    const GradientEstimator estimator =
        parseGradientEstimator(m.gradientEstimator, "gradientEstimator");
    const std::array<double, 3> invSpacing{1 / info.spacingMm[0], 1 / info.spacingMm[1],
                                           1 / info.spacingMm[2]};
    const double sigma = m.gradientNoiseSigma / std::pow(std::sqrt(8.0), level);
    auto fetch = [&](int64_t i, int64_t j, int64_t k) {
        return density[size_t(i + d[0] * (j + d[1] * k))];
    };
    for (int64_t k = 0; k < d[2]; ++k)
        for (int64_t j = 0; j < d[1]; ++j)
            for (int64_t i = 0; i < d[0]; ++i) {
                const auto g = estimateGradient(estimator, fetch, i, j, k, d, invSpacing, sigma);
                count(h, fetch(i, j, k), gradientMagnitude(g));
            }
}

}  // namespace

Histogram2D histogram2D(StoreReader& reader, int level, int binsValue, int binsGradient) {
    const StoreManifest& m = reader.manifest();
    if (level < 0 || size_t(level) >= m.levels.size())
        fail(ErrorCategory::Usage, "histogram: level ", level, " (the store has 0..",
             m.levels.size() - 1, ")");
    if (binsValue < 1 || binsValue > 4096 || binsGradient < 1 || binsGradient > 4096)
        fail(ErrorCategory::Usage, "histogram: bins must be in 1..4096");
    Histogram2D h;
    h.valueRange = {m.valueRange[0], m.valueRange[1]};
    h.gradientRange = {0.0, m.levels[size_t(level)].gradientMagnitudeRange[1]};
    h.binsValue = binsValue;
    h.binsGradient = binsGradient;
    h.counts.assign(size_t(binsValue) * size_t(binsGradient), 0);
    if (m.hasChannel(Channel::GradientMagnitude))
        countBricks(h, reader, level);
    else
        countLevel(h, reader, level);
    return h;
}

}  // namespace volcast::store
