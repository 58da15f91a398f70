#include "store/Histogram2D.h"

#include "core/Error.h"

#include <algorithm>
#include <cmath>

namespace volcast::store {

Histogram2D histogram2D(StoreReader& reader, int level, int binsValue, int binsGradient) {
    const StoreManifest& m = reader.manifest();
    if (level < 0 || size_t(level) >= m.levels.size())
        fail(ErrorCategory::Usage, "histogram: level ", level, " (the store has 0..",
             m.levels.size() - 1, ")");
    if (binsValue < 1 || binsValue > 4096 || binsGradient < 1 || binsGradient > 4096)
        fail(ErrorCategory::Usage, "histogram: bins must be in 1..4096");
    const LevelInfo& info = m.levels[size_t(level)];
    const LevelLayout& L = info.layout;
    Histogram2D h;
    h.valueRange = {m.valueRange[0], m.valueRange[1]};
    h.gradientRange = {0.0, info.gradientMagnitudeRange[1]};
    h.binsValue = binsValue;
    h.binsGradient = binsGradient;
    h.counts.assign(size_t(binsValue) * size_t(binsGradient), 0);
    const auto bin = [](double x, const std::array<double, 2>& r, int n) {
        const double w = r[1] - r[0];
        if (!(w > 0)) return 0;
        return std::clamp(int(std::floor((x - r[0]) / w * n)), 0, n - 1);
    };
    const double background = m.background.value_or(0.0);
    std::vector<float> density, magnitude;
    for (int64_t z = 0; z < L.bricks[2]; ++z)
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x) {
                const Index3 b{x, y, z};
                const Index3 e = brickExtent(L, m.brickSize, b);
                const int64_t n = e[0] * e[1] * e[2];
                if (reader.brickSummary(level, b).empty) {
                    h.counts[size_t(bin(background, h.valueRange, binsValue))] += n;
                    continue;
                }
                reader.readBrick(level, Channel::Density, b, density);
                reader.readBrick(level, Channel::GradientMagnitude, b, magnitude);
                for (size_t i = 0; i < density.size(); ++i)
                    ++h.counts[size_t(bin(magnitude[i], h.gradientRange, binsGradient)) *
                                   size_t(binsValue) +
                               size_t(bin(density[i], h.valueRange, binsValue))];
            }
    return h;
}

}  // namespace volcast::store
