#pragma once
/// @file Gradient.h
/// Gradient estimators of the paper (section III) on voxel grids.
///
/// - cd6: central differences over the six face neighbours (eq. 1), divided by the spacing.
/// - cd27: the 3x3x3 estimator: central differences along one axis averaged over the 3x3
///   neighbours across it with Sobel weights (1 2 1) x (1 2 1) / 16. It is exact on linear
///   fields like cd6, and smoother (less noise-sensitive); see the README for its accuracy.
///
/// Boundary rule (both): an index outside the volume is clamped to the edge, and the difference
/// is divided by the distance actually spanned, so the derivative at a face is the one-sided
/// difference. Both estimators are therefore exact on linear fields everywhere; cd6 is exact on
/// quadratic fields away from the faces. An axis of a single voxel has a zero derivative.

#include <array>
#include <cmath>
#include <cstdint>
#include <string>

namespace volcast {

enum class GradientEstimator { Cd6, Cd27 };

const char* toString(GradientEstimator e);  ///< "cd6", "cd27"
/// Parses "cd6" / "cd27"; throws Error(Usage) naming @p what otherwise.
GradientEstimator parseGradientEstimator(const std::string& name, const std::string& what);

/// Gradient (units per mm) at voxel (i, j, k) of a grid of @p dims voxels. @p fetch(i, j, k)
/// returns the voxel value for indices already clamped into the grid. @p invSpacing is 1/mm.
/// A double rounded to float, saturating at +-FLT_MAX instead of overflowing to infinity:
/// differences of extreme float data (+-3.4e38) must not put Inf into a store.
inline float saturateToFloat(double v) {
    constexpr double MAX = 3.4028234663852886e38;
    return float(v > MAX ? MAX : v < -MAX ? -MAX : v);
}

/// Gradient (units per mm) at voxel (i, j, k) of a grid of @p dims voxels. @p fetch(i, j, k)
/// returns the voxel value for indices already clamped into the grid. @p invSpacing is 1/mm.
/// Computed in double and saturated to float, so finite input always gives a finite result.
template <typename Fetch>
inline std::array<float, 3> estimateGradient(GradientEstimator estimator, const Fetch& fetch,
                                             int64_t i, int64_t j, int64_t k,
                                             const std::array<int64_t, 3>& dims,
                                             const std::array<double, 3>& invSpacing) {
    const int64_t p[3] = {i, j, k};
    int64_t lo[3], hi[3];
    double scale[3];
    for (int a = 0; a < 3; ++a) {
        lo[a] = p[a] > 0 ? p[a] - 1 : 0;
        hi[a] = p[a] + 1 < dims[a] ? p[a] + 1 : dims[a] - 1;
        const int64_t span = hi[a] - lo[a];
        scale[a] = span > 0 ? invSpacing[a] / double(span) : 0.0;
    }
    auto f = [&](int64_t x, int64_t y, int64_t z) { return double(fetch(x, y, z)); };
    if (estimator == GradientEstimator::Cd6) {
        return {saturateToFloat((f(hi[0], j, k) - f(lo[0], j, k)) * scale[0]),
                saturateToFloat((f(i, hi[1], k) - f(i, lo[1], k)) * scale[1]),
                saturateToFloat((f(i, j, hi[2]) - f(i, j, lo[2])) * scale[2])};
    }
    // cd27: Sobel-weighted average of the nine parallel differences per axis. Clamped cross
    // neighbours repeat the centre row, which keeps linear fields exact at the faces.
    constexpr double w[3] = {1.0, 2.0, 1.0};
    const int64_t xs[3] = {lo[0], i, hi[0]}, ys[3] = {lo[1], j, hi[1]}, zs[3] = {lo[2], k, hi[2]};
    double gx = 0, gy = 0, gz = 0;
    for (int b = 0; b < 3; ++b) {
        for (int c = 0; c < 3; ++c) {
            const double wbc = w[b] * w[c];
            gx += wbc * (f(hi[0], ys[b], zs[c]) - f(lo[0], ys[b], zs[c]));
            gy += wbc * (f(xs[b], hi[1], zs[c]) - f(xs[b], lo[1], zs[c]));
            gz += wbc * (f(xs[b], ys[c], hi[2]) - f(xs[b], ys[c], lo[2]));
        }
    }
    return {saturateToFloat(gx * scale[0] / 16.0), saturateToFloat(gy * scale[1] / 16.0),
            saturateToFloat(gz * scale[2] / 16.0)};
}

/// |g| in double, saturated to float.
inline float gradientMagnitude(const std::array<float, 3>& g) {
    const double x = g[0], y = g[1], z = g[2];
    return saturateToFloat(std::sqrt(x * x + y * y + z * z));
}

}  // namespace volcast
