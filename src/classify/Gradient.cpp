#include "classify/Gradient.h"

#include "core/Error.h"

#include <algorithm>
#include <cmath>

namespace volcast {

const char* toString(GradientEstimator e) {
    switch (e) {
    case GradientEstimator::Cd6: return "cd6";
    case GradientEstimator::Cd27: return "cd27";
    case GradientEstimator::Adaptive: return "adaptive";
    }
    return "?";
}

GradientEstimator parseGradientEstimator(const std::string& name, const std::string& what) {
    if (name == "cd6") return GradientEstimator::Cd6;
    if (name == "cd27") return GradientEstimator::Cd27;
    if (name == "adaptive") return GradientEstimator::Adaptive;
    fail(ErrorCategory::Usage, what, ": unknown gradient estimator '", name,
         "' (expected cd6, cd27 or adaptive)");
}

int gradientReach(GradientEstimator e) { return e == GradientEstimator::Adaptive ? 3 : 1; }

NoiseEstimator::NoiseEstimator(const std::array<int64_t, 3>& dims, int64_t maxSamples)
    : mDims(dims) {
    const int64_t interior = std::max<int64_t>(dims[0] - 2, 0) * std::max<int64_t>(dims[1] - 2, 0) *
                             std::max<int64_t>(dims[2] - 2, 0);
    // An odd stride: consecutive samples do not line up in columns of even-sized planes.
    mStride = std::max<int64_t>(1, interior / std::max<int64_t>(maxSamples, 1)) | 1;
}

void NoiseEstimator::push(const float* plane) {
    const int64_t nx = mDims[0], ny = mDims[1];
    if (mPlanes.size() == 3) {
        std::rotate(mPlanes.begin(), mPlanes.begin() + 1, mPlanes.end());
        mPlanes.back().assign(plane, plane + nx * ny);
    } else {
        mPlanes.emplace_back(plane, plane + nx * ny);
    }
    ++mReceived;
    if (mPlanes.size() < 3 || nx < 3 || ny < 3) return;
    // Interior voxels of the middle plane z = mReceived - 2, numbered across the whole volume
    // so that the stride runs on from plane to plane.
    const int64_t perPlane = (nx - 2) * (ny - 2);
    const int64_t first = (mReceived - 3) * perPlane;
    int64_t start = (mStride - first % mStride) % mStride;
    constexpr double w[3] = {1, -2, 1};
    for (int64_t n = start; n < perPlane; n += mStride) {
        const int64_t i = 1 + n % (nx - 2), j = 1 + n / (nx - 2);
        double r = 0;
        const float v0 = mPlanes[0][size_t(j * nx + i)];
        bool constant = true;
        for (int c = 0; c < 3; ++c)
            for (int b = 0; b < 3; ++b) {
                const float* row = mPlanes[size_t(c)].data() + (j + b - 1) * nx + i - 1;
                for (int a = 0; a < 3; ++a) {
                    r += w[a] * w[b] * w[c] * double(row[a]);
                    constant = constant && row[a] == v0;
                }
            }
        if (!constant && std::isfinite(r)) mResiduals.push_back(float(std::fabs(r)));
    }
}

double NoiseEstimator::sigma() const {
    if (mResiduals.empty()) return 0;
    std::vector<float> r = mResiduals;
    auto mid = r.begin() + long(r.size() / 2);
    std::nth_element(r.begin(), mid, r.end());
    return double(*mid) / (0.6744897501960817 * std::sqrt(216.0));
}

}  // namespace volcast
