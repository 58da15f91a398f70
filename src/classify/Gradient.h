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
#include <cstdint>
#include <string>

namespace volcast {

enum class GradientEstimator { Cd6, Cd27 };

const char* toString(GradientEstimator e);  ///< "cd6", "cd27"
/// Parses "cd6" / "cd27"; throws Error(Usage) naming @p what otherwise.
GradientEstimator parseGradientEstimator(const std::string& name, const std::string& what);

/// Gradient (units per mm) at voxel (i, j, k) of a grid of @p dims voxels. @p fetch(i, j, k)
/// returns the voxel value for indices already clamped into the grid. @p invSpacing is 1/mm.
template <typename Fetch>
inline std::array<float, 3> estimateGradient(GradientEstimator estimator, const Fetch& fetch,
                                             int64_t i, int64_t j, int64_t k,
                                             const std::array<int64_t, 3>& dims,
                                             const std::array<double, 3>& invSpacing) {
    const int64_t p[3] = {i, j, k};
    int64_t lo[3], hi[3];
    float scale[3];
    for (int a = 0; a < 3; ++a) {
        lo[a] = p[a] > 0 ? p[a] - 1 : 0;
        hi[a] = p[a] + 1 < dims[a] ? p[a] + 1 : dims[a] - 1;
        const int64_t span = hi[a] - lo[a];
        scale[a] = span > 0 ? float(invSpacing[a] / double(span)) : 0.0f;
    }
    if (estimator == GradientEstimator::Cd6) {
        return {(fetch(hi[0], j, k) - fetch(lo[0], j, k)) * scale[0],
                (fetch(i, hi[1], k) - fetch(i, lo[1], k)) * scale[1],
                (fetch(i, j, hi[2]) - fetch(i, j, lo[2])) * scale[2]};
    }
    // cd27: Sobel-weighted average of the nine parallel differences per axis. Clamped cross
    // neighbours repeat the centre row, which keeps linear fields exact at the faces.
    constexpr float w[3] = {1.0f, 2.0f, 1.0f};
    const int64_t xs[3] = {lo[0], i, hi[0]}, ys[3] = {lo[1], j, hi[1]}, zs[3] = {lo[2], k, hi[2]};
    float gx = 0, gy = 0, gz = 0;
    for (int b = 0; b < 3; ++b) {
        for (int c = 0; c < 3; ++c) {
            const float wbc = w[b] * w[c];
            gx += wbc * (fetch(hi[0], ys[b], zs[c]) - fetch(lo[0], ys[b], zs[c]));
            gy += wbc * (fetch(xs[b], hi[1], zs[c]) - fetch(xs[b], lo[1], zs[c]));
            gz += wbc * (fetch(xs[b], ys[c], hi[2]) - fetch(xs[b], ys[c], lo[2]));
        }
    }
    return {gx * scale[0] / 16.0f, gy * scale[1] / 16.0f, gz * scale[2] / 16.0f};
}

}  // namespace volcast
