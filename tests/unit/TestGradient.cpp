// Gradient estimators (src/classify/Gradient.h) against analytic gradients.
#include "classify/Gradient.h"
#include "synth/Phantom.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <numbers>
#include <random>
#include <vector>

using namespace volcast;

namespace {

struct Grid {
    std::array<int64_t, 3> dims;
    std::array<double, 3> spacing;
    std::vector<float> v;
    float at(int64_t i, int64_t j, int64_t k) const {
        return v[size_t(i + dims[0] * (j + dims[1] * k))];
    }
    std::array<float, 3> gradient(GradientEstimator e, int64_t i, int64_t j, int64_t k) const {
        const std::array<double, 3> inv{1 / spacing[0], 1 / spacing[1], 1 / spacing[2]};
        return estimateGradient(
            e, [&](int64_t a, int64_t b, int64_t c) { return at(a, b, c); }, i, j, k, dims, inv);
    }
};

/// Samples f(x, y, z) (world mm, voxel centres at index * spacing) on a grid.
Grid sample(std::array<int64_t, 3> dims, std::array<double, 3> spacing,
            const std::function<double(double, double, double)>& f) {
    Grid g{dims, spacing, {}};
    g.v.resize(size_t(dims[0] * dims[1] * dims[2]));
    for (int64_t k = 0; k < dims[2]; ++k)
        for (int64_t j = 0; j < dims[1]; ++j)
            for (int64_t i = 0; i < dims[0]; ++i)
                g.v[size_t(i + dims[0] * (j + dims[1] * k))] =
                    float(f(double(i) * spacing[0], double(j) * spacing[1], double(k) * spacing[2]));
    return g;
}

constexpr GradientEstimator BOTH[] = {GradientEstimator::Cd6, GradientEstimator::Cd27};

}  // namespace

TEST(Gradient, ExactOnLinearFieldsEverywhere) {
    // Anisotropic spacing: the estimate must be the physical gradient (units per mm).
    const std::array<double, 3> spacing{0.5, 1.25, 3.0};
    const Grid g = sample({9, 7, 6}, spacing,
                          [](double x, double y, double z) { return 3 * x - 2 * y + 0.5 * z + 7; });
    for (GradientEstimator e : BOTH)
        for (int64_t k = 0; k < 6; ++k)
            for (int64_t j = 0; j < 7; ++j)
                for (int64_t i = 0; i < 9; ++i) {  // faces included: one-sided differences
                    const auto d = g.gradient(e, i, j, k);
                    EXPECT_NEAR(d[0], 3.0, /*maxAbsError=*/2e-5) << toString(e) << " " << i;
                    EXPECT_NEAR(d[1], -2.0, 2e-5) << toString(e) << " " << j;
                    EXPECT_NEAR(d[2], 0.5, 2e-5) << toString(e) << " " << k;
                }
}

TEST(Gradient, Cd6ExactOnQuadraticsAwayFromFaces) {
    const std::array<double, 3> spacing{1.0, 0.5, 2.0};
    auto f = [](double x, double y, double z) { return x * x - 0.5 * y * y + 0.25 * z * z + x * y; };
    const Grid g = sample({8, 8, 8}, spacing, f);
    for (int64_t k = 1; k < 7; ++k)
        for (int64_t j = 1; j < 7; ++j)
            for (int64_t i = 1; i < 7; ++i) {
                const double x = double(i) * spacing[0], y = double(j) * spacing[1],
                             z = double(k) * spacing[2];
                const auto d = g.gradient(GradientEstimator::Cd6, i, j, k);
                EXPECT_NEAR(d[0], 2 * x + y, 1e-4);
                EXPECT_NEAR(d[1], -y + x, 1e-4);
                EXPECT_NEAR(d[2], 0.5 * z, 1e-4);
            }
}

TEST(Gradient, SingleVoxelAxisHasZeroDerivative) {
    const Grid g = sample({5, 1, 5}, {1, 1, 1}, [](double x, double, double z) { return x + z; });
    for (GradientEstimator e : BOTH) {
        const auto d = g.gradient(e, 2, 0, 2);
        EXPECT_FLOAT_EQ(d[0], 1.0f);
        EXPECT_EQ(d[1], 0.0f);
        EXPECT_FLOAT_EQ(d[2], 1.0f);
    }
}

namespace {
struct ErrorStats {
    double meanAngleDeg = 0, p95AngleDeg = 0, meanRelMagnitude = 0, p95RelMagnitude = 0;
    size_t count = 0;
};

/// Angular and relative magnitude error of @p e on the Marschner-Lobb signal (f_M = 6,
/// alpha = 0.25) at the grid points within 0.05 of the 0.5 isosurface (where a renderer
/// shades), away from the faces.
/// With @p noiseSigma > 0, Gaussian noise of that standard deviation (the signal's range is
/// [0, 1]) is added to every voxel, from a fixed seed; the points are chosen on the clean
/// signal, so both regimes are measured at the same places.
ErrorStats marschnerLobbError(int64_t n, GradientEstimator e, double noiseSigma = 0) {
    const double h = 2.0 / double(n - 1);
    const Grid clean = sample({n, n, n}, {h, h, h}, [](double x, double y, double z) {
        return synth::marschnerLobb(x - 1, y - 1, z - 1);
    });
    Grid noisy = clean;
    if (noiseSigma > 0) {
        std::mt19937 rng(12345);
        std::normal_distribution<double> noise(0.0, noiseSigma);
        for (float& v : noisy.v) v = float(double(v) + noise(rng));
    }
    const Grid& g = noisy;
    std::vector<double> angles, mags;
    for (int64_t k = 1; k < n - 1; ++k)
        for (int64_t j = 1; j < n - 1; ++j)
            for (int64_t i = 1; i < n - 1; ++i) {
                if (std::fabs(clean.at(i, j, k) - 0.5) > 0.05) continue;
                const auto a = synth::marschnerLobbGradient(-1 + h * i, -1 + h * j, -1 + h * k);
                const auto d = g.gradient(e, i, j, k);
                const double na = std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
                const double nd = std::sqrt(double(d[0]) * d[0] + double(d[1]) * d[1] +
                                            double(d[2]) * d[2]);
                if (na < 1e-6 || nd < 1e-12) continue;
                const double c = (a[0] * d[0] + a[1] * d[1] + a[2] * d[2]) / (na * nd);
                angles.push_back(std::acos(std::clamp(c, -1.0, 1.0)) * 180 / std::numbers::pi);
                mags.push_back(std::fabs(nd - na) / na);
            }
    ErrorStats s;
    s.count = angles.size();
    auto mean = [](const std::vector<double>& v) {
        double sum = 0;
        for (double x : v) sum += x;
        return sum / double(v.size());
    };
    auto p95 = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v[size_t(0.95 * double(v.size() - 1))];
    };
    s.meanAngleDeg = mean(angles);
    s.p95AngleDeg = p95(angles);
    s.meanRelMagnitude = mean(mags);
    s.p95RelMagnitude = p95(mags);
    return s;
}
}  // namespace

TEST(Gradient, MarschnerLobbAccuracyWithinMeasuredBounds) {
    struct Case {
        int64_t n;
        GradientEstimator e;
        double meanDeg, p95Deg, meanRel, p95Rel;
    };
    // Bounds are the values measured on 2026-12-12 (in comments) plus ~5%: the computation is
    // deterministic, so a change beyond that is a change of the estimator. 41^3 undersamples
    // f_M = 6 (about 3.4 samples per period), hence the large errors there; the 64^3 means
    // reproduce the reference figures (cd6 7.0 deg, 3x3x3 Sobel 8.7 deg).
    const Case cases[] = {
        {41, GradientEstimator::Cd6, 26.0, 56.0, 0.50, 0.82},   // 24.77 53.39 0.472 0.782
        {41, GradientEstimator::Cd27, 34.5, 57.5, 0.65, 0.90},  // 32.75 54.48 0.613 0.852
        {64, GradientEstimator::Cd6, 7.5, 15.2, 0.255, 0.455},  // 7.13 14.47 0.241 0.433
        {64, GradientEstimator::Cd27, 9.25, 20.5, 0.375, 0.55}, // 8.79 19.54 0.355 0.521
    };
    for (const Case& c : cases) {
        const ErrorStats s = marschnerLobbError(c.n, c.e);
        std::printf("ML %lld^3 %s: %zu points, angle mean %.3f p95 %.3f deg, |g| rel mean %.4f p95 %.4f\n",
                    (long long)c.n, toString(c.e), s.count, s.meanAngleDeg, s.p95AngleDeg,
                    s.meanRelMagnitude, s.p95RelMagnitude);
        ASSERT_GT(s.count, 1000u);
        EXPECT_LE(s.meanAngleDeg, c.meanDeg);
        EXPECT_LE(s.p95AngleDeg, c.p95Deg);
        EXPECT_LE(s.meanRelMagnitude, c.meanRel);
        EXPECT_LE(s.p95RelMagnitude, c.p95Rel);
    }
}

TEST(Gradient, MarschnerLobbAccuracyUnderNoise) {
    // The second regime of issue 7: real CT and MR are noisy. 64^3, Gaussian noise of 1% and
    // 3% of the signal's range. Bounds: measured 2026-12-12 (in comments) plus ~5%. The
    // smoother 3x3x3 Sobel estimator overtakes cd6 as soon as there is noise (the issue's
    // orientation figures: cd6 12.0 / Sobel 9.6 deg at 1%, 27.4 / 15.0 deg at 3%).
    struct Case {
        GradientEstimator e;
        double sigma, meanDeg, p95Deg;
    };
    const Case cases[] = {
        {GradientEstimator::Cd6, 0.01, 12.7, 32.1},    // 12.07 30.56
        {GradientEstimator::Cd27, 0.01, 10.25, 23.25}, // 9.73 22.12
        {GradientEstimator::Cd6, 0.03, 28.7, 78.5},    // 27.31 74.69
        {GradientEstimator::Cd27, 0.03, 15.65, 40.0},  // 14.88 38.10
    };
    for (double sigma : {0.01, 0.03})
        EXPECT_LT(marschnerLobbError(64, GradientEstimator::Cd27, sigma).meanAngleDeg,
                  marschnerLobbError(64, GradientEstimator::Cd6, sigma).meanAngleDeg);
    for (const Case& c : cases) {
        const ErrorStats s = marschnerLobbError(64, c.e, c.sigma);
        std::printf("ML 64^3 %s, noise %.0f%%: angle mean %.3f p95 %.3f deg, |g| rel mean %.4f\n",
                    toString(c.e), 100 * c.sigma, s.meanAngleDeg, s.p95AngleDeg, s.meanRelMagnitude);
        EXPECT_LE(s.meanAngleDeg, c.meanDeg);
        EXPECT_LE(s.p95AngleDeg, c.p95Deg);
    }
}
