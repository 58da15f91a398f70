// Compiled with -ffinite-math-only -fno-signed-zeros (CMakeLists.txt): float min/max
// reductions vectorise only when the compiler may ignore NaN and the sign of zero, which holds
// here (inputs are finite; min/max of +0 and -0 may pick either, both compare equal).
#include "store/BrickStats.h"

#include <algorithm>

namespace volcast::store {

BrickStats computeBrickStats(const float* density, const float* gradientMagnitude, size_t n,
                             float background) {
    float dmin = density[0], dmax = density[0];
    float gmin = gradientMagnitude[0], gmax = gradientMagnitude[0];
    int differs = 0, nonZero = 0;
    for (size_t i = 0; i < n; ++i) {
        const float d = density[i], g = gradientMagnitude[i];
        dmin = std::min(dmin, d);
        dmax = std::max(dmax, d);
        gmin = std::min(gmin, g);
        gmax = std::max(gmax, g);
        differs |= int(d != background);
        nonZero |= int(g != 0.0f);
    }
    return {dmin, dmax, gmin, gmax, differs != 0, nonZero != 0};
}

}  // namespace volcast::store
