#pragma once
/// @file Gradient.h
/// Gradient estimators of the paper (section III) on voxel grids.
///
/// - cd6: central differences over the six face neighbours (eq. 1), divided by the spacing.
/// - cd27: the 3x3x3 estimator: central differences along one axis averaged over the 3x3
///   neighbours across it with Sobel weights (1 2 1) x (1 2 1) / 16. It is exact on linear
///   fields like cd6, and smoother (less noise-sensitive); see docs/benchmarks/estimators.md for
///   its accuracy.
///
/// - adaptive: ours, not the paper's (docs/gradients.md). Five candidate
///   estimators, sharpest (least bias, most noise) first: 4th-order central differences
///   (1 -8 0 8 -1)/12; the same with (1 2 1)/4 smoothing across the axis; cd27 (Sobel); 4th-order
///   differences with (1 4 6 4 1)/16 smoothing across; central differences with that smoothing.
///   Per voxel, starting from the sharpest, it moves on to the next smoother candidate while
///   |g_next - g_current|^2 stays below THRESHOLD times that difference's noise variance
///   (sigma^2 times the summed squared weight difference): a sequential test that keeps
///   sharpness where the signal needs it and smooths where the difference is noise alone
///   (in the spirit of Lepski's method and the intersection of confidence intervals).
///   sigma is the volume's noise level (NoiseEstimator; the converter runs a noise pass first
///   and records it). On clean data (sigma ~ 0) it is the 4th-order estimate. At render time
///   it costs what any precomputed gradient costs: one fetch per sample.
///
/// Boundary rule: an index outside the volume is clamped to the edge, and the difference is
/// divided by the distance actually spanned, so the derivative at a face is the one-sided
/// difference. The adaptive estimator uses cd27 within three voxels of a face. All estimators
/// are exact on linear fields everywhere (each adaptive candidate is); cd6 is exact on
/// quadratic fields away from the faces. An axis of a single voxel has a zero derivative.

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace volcast {

enum class GradientEstimator { Cd6, Cd27, Adaptive };

const char* toString(GradientEstimator e);  ///< "cd6", "cd27", "adaptive"
/// Parses "cd6" / "cd27" / "adaptive"; throws Error(Usage) naming @p what otherwise.
GradientEstimator parseGradientEstimator(const std::string& name, const std::string& what);
/// How many voxels the stencil reaches from its centre (1, 1, 3): the converter's plane halo.
int gradientReach(GradientEstimator e);

namespace gradient_detail {
/// The adaptive rule's threshold on |g_i - g_j|^2 in units of its noise variance (a chi-square
/// variable with 3 degrees of freedom when the two agree but for noise; 20 is its 99.98%
/// point). Chosen on the 64^3 study (docs/benchmarks/estimators.md: swept 3..50), then held fixed
/// for 41^3 and 128^3.
constexpr double THRESHOLD = 20.0;
constexpr int CANDIDATES = 5;
/// The candidates as separable filters over offsets -3..3 (per voxel): the derivative along
/// the axis, and the smoothing across each of the other two.
constexpr double ALONG[CANDIDATES][7] = {
    {0, 1.0 / 12, -8.0 / 12, 0, 8.0 / 12, -1.0 / 12, 0},
    {0, 1.0 / 12, -8.0 / 12, 0, 8.0 / 12, -1.0 / 12, 0},
    {0, 0, -0.5, 0, 0.5, 0, 0},
    {0, 1.0 / 12, -8.0 / 12, 0, 8.0 / 12, -1.0 / 12, 0},
    {0, 0, -0.5, 0, 0.5, 0, 0}};
constexpr double ACROSS[CANDIDATES][7] = {
    {0, 0, 0, 1, 0, 0, 0},
    {0, 0, 0.25, 0.5, 0.25, 0, 0},
    {0, 0, 0.25, 0.5, 0.25, 0, 0},
    {0, 1.0 / 16, 4.0 / 16, 6.0 / 16, 4.0 / 16, 1.0 / 16, 0},
    {0, 1.0 / 16, 4.0 / 16, 6.0 / 16, 4.0 / 16, 1.0 / 16, 0}};
/// Sum of squared differences of the 7x7x7 weights of candidates i and j: the noise variance
/// of a component of g_i - g_j in units of sigma^2 (checked against ALONG and ACROSS by
/// TestGradient).
constexpr double DIFF_GAIN2[CANDIDATES][CANDIDATES] = {
    {0.0, 0.5783420138888888, 0.6397569444444443, 0.7163704766167533, 0.7526618109809027},
    {0.5783420138888888, 0.0, 0.009765624999999998, 0.018128289116753443, 0.034128824869791685},
    {0.6397569444444443, 0.009765624999999998, 0.0, 0.007603115505642356, 0.010040283203125},
    {0.7163704766167533, 0.018128289116753443, 0.007603115505642356, 0.0, 0.005192226833767359},
    {0.7526618109809027, 0.034128824869791685, 0.010040283203125, 0.005192226833767359, 0.0}};
}  // namespace gradient_detail

/// A double rounded to float, saturating at +-FLT_MAX instead of overflowing to infinity:
/// differences of extreme float data (+-3.4e38) must not put Inf into a store.
inline float saturateToFloat(double v) {
    constexpr double MAX = 3.4028234663852886e38;
    return float(v > MAX ? MAX : v < -MAX ? -MAX : v);
}

/// The adaptive estimator at an interior voxel (three or more voxels from every face).
template <typename Fetch>
inline std::array<float, 3> adaptiveGradient(const Fetch& fetch, int64_t i, int64_t j, int64_t k,
                                             const std::array<double, 3>& invSpacing,
                                             double noiseSigma) {
    using namespace gradient_detail;
    constexpr int R = 3, W = 2 * R + 1;
    double v[W][W][W];  // v[c][b][a] = f(i + a - R, j + b - R, k + c - R)
    for (int c = 0; c < W; ++c)
        for (int b = 0; b < W; ++b)
            for (int a = 0; a < W; ++a) v[c][b][a] = double(fetch(i + a - R, j + b - R, k + c - R));
    double g[CANDIDATES][3];  // g[candidate][axis], per voxel
    // Separable sums: smooth across two axes, differentiate along the third. Candidates that
    // share a smoothing (consecutive rows of ACROSS) share its sums.
    double tx[W][W], ty[W][W], txy[W];  // tx[c][a]: smoothed across y; ty[c][b]: across x
    for (int n = 0; n < CANDIDATES; ++n) {
        const double* A = ALONG[n];
        const double* C = ACROSS[n];
        if (n == 0 || !std::equal(C, C + W, ACROSS[n - 1])) {
            for (int c = 0; c < W; ++c) {
                for (int q = 0; q < W; ++q) tx[c][q] = ty[c][q] = 0;
                for (int b = 0; b < W; ++b)
                    for (int a = 0; a < W; ++a) {
                        tx[c][a] += C[b] * v[c][b][a];
                        ty[c][b] += C[a] * v[c][b][a];
                    }
                txy[c] = 0;  // smoothed across x and y, for g_z
                for (int q = 0; q < W; ++q) txy[c] += C[q] * ty[c][q];
            }
        }
        double gx = 0, gy = 0, gz = 0;
        for (int c = 0; c < W; ++c) {
            for (int q = 0; q < W; ++q) {
                gx += C[c] * A[q] * tx[c][q];
                gy += C[c] * A[q] * ty[c][q];
            }
            gz += A[c] * txy[c];
        }
        g[n][0] = gx, g[n][1] = gy, g[n][2] = gz;
    }
    // Sequential test, sharpest first: move to the next smoother candidate while its
    // difference from the current choice is explained by noise alone.
    int chosen = 0;
    const double variance = noiseSigma * noiseSigma;
    for (int n = 1; n < CANDIDATES; ++n) {
        double d2 = 0;
        for (int a = 0; a < 3; ++a) d2 += (g[n][a] - g[chosen][a]) * (g[n][a] - g[chosen][a]);
        if (!(d2 <= THRESHOLD * DIFF_GAIN2[chosen][n] * variance)) break;
        chosen = n;
    }
    return {saturateToFloat(g[chosen][0] * invSpacing[0]),
            saturateToFloat(g[chosen][1] * invSpacing[1]),
            saturateToFloat(g[chosen][2] * invSpacing[2])};
}

/// Gradient (units per mm) at voxel (i, j, k) of a grid of @p dims voxels. @p fetch(i, j, k)
/// returns the voxel value for indices already clamped into the grid. @p invSpacing is 1/mm.
/// Computed in double and saturated to float, so finite input always gives a finite result.
/// @p noiseSigma (value units) is the adaptive estimator's noise level; the others ignore it.
template <typename Fetch>
inline std::array<float, 3> estimateGradient(GradientEstimator estimator, const Fetch& fetch,
                                             int64_t i, int64_t j, int64_t k,
                                             const std::array<int64_t, 3>& dims,
                                             const std::array<double, 3>& invSpacing,
                                             double noiseSigma = 0) {
    if (estimator == GradientEstimator::Adaptive) {
        if (i >= 3 && j >= 3 && k >= 3 && i + 3 < dims[0] && j + 3 < dims[1] && k + 3 < dims[2])
            return adaptiveGradient(fetch, i, j, k, invSpacing, noiseSigma);
        estimator = GradientEstimator::Cd27;  // near a face: the one-sided rule of cd27
    }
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

/// Estimates the standard deviation of white noise in a volume fed plane by plane, for the
/// adaptive estimator: the median absolute value of r = D2x D2y D2z f (the product of second
/// differences (1 -2 1) along each axis, noise gain sqrt(216)), divided by 0.6745 (the MAD of
/// a unit Gaussian). r vanishes wherever the signal is locally at most linear along any one
/// axis, so smooth structure barely leaks into it, and the median ignores the edges where it
/// does. Stencils whose 27 values are all equal (padding, background, clipped data) carry no
/// information about the noise and are skipped. At most @p maxSamples evenly strided voxels are
/// kept: memory is bounded whatever the volume's size.
class NoiseEstimator {
public:
    NoiseEstimator(const std::array<int64_t, 3>& dims, int64_t maxSamples = int64_t(1) << 22);
    /// The next z-plane (x fastest), dims[0] * dims[1] values.
    void push(const float* plane);
    /// The estimate (value units); 0 when there were no informative stencils.
    double sigma() const;
    size_t samples() const { return mResiduals.size(); }

private:
    std::array<int64_t, 3> mDims;
    int64_t mStride;
    int64_t mReceived = 0;
    std::vector<std::vector<float>> mPlanes;  ///< the last three planes
    std::vector<float> mResiduals;
};

/// |g|: in float, the expression the converter's vectorised loop evaluates (so that a magnitude
/// derived from a stored gradient equals the one summarised at conversion), and in double
/// saturated to float where the float sum overflows (extreme data), so it is always finite.
inline float gradientMagnitude(const std::array<float, 3>& g) {
    const float m = std::sqrt(g[0] * g[0] + g[1] * g[1] + g[2] * g[2]);
    if (std::isfinite(m)) return m;
    const double x = g[0], y = g[1], z = g[2];
    return saturateToFloat(std::sqrt(x * x + y * y + z * z));
}

}  // namespace volcast
