// Gradient estimators (src/classify/Gradient.h) against analytic gradients.
#include "classify/Gradient.h"
#include "study/EstimatorAccuracy.h"
#include "synth/Phantom.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <map>
#include <stdexcept>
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
    std::array<float, 3> gradient(GradientEstimator e, int64_t i, int64_t j, int64_t k,
                                  double noiseSigma = 0) const {
        const std::array<double, 3> inv{1 / spacing[0], 1 / spacing[1], 1 / spacing[2]};
        return estimateGradient(
            e, [&](int64_t a, int64_t b, int64_t c) { return at(a, b, c); }, i, j, k, dims, inv,
            noiseSigma);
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

constexpr GradientEstimator ALL[] = {GradientEstimator::Cd6, GradientEstimator::Cd27,
                                     GradientEstimator::Adaptive};

}  // namespace

TEST(Gradient, ExactOnLinearFieldsEverywhere) {
    // Anisotropic spacing: the estimate must be the physical gradient (units per mm). 9x8x8
    // voxels so that the adaptive estimator has interior voxels (three from every face); it
    // is exact whichever candidate it picks, so a noise level must not matter either.
    const std::array<double, 3> spacing{0.5, 1.25, 3.0};
    const Grid g = sample({9, 8, 8}, spacing,
                          [](double x, double y, double z) { return 3 * x - 2 * y + 0.5 * z + 7; });
    for (GradientEstimator e : ALL)
        for (double sigma : {0.0, 0.3})
            for (int64_t k = 0; k < 8; ++k)
                for (int64_t j = 0; j < 8; ++j)
                    for (int64_t i = 0; i < 9; ++i) {  // faces included: one-sided differences
                        const auto d = g.gradient(e, i, j, k, sigma);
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
    for (GradientEstimator e : ALL) {
        const auto d = g.gradient(e, 2, 0, 2);
        EXPECT_FLOAT_EQ(d[0], 1.0f);
        EXPECT_EQ(d[1], 0.0f);
        EXPECT_FLOAT_EQ(d[2], 1.0f);
    }
}

namespace {
/// The study's row for @p method at @p n^3, @p noise, grid points or rays (computed once).
const study::AccuracyRow& studyRow(int64_t n, double noise, const std::string& method,
                                   const std::string& where) {
    static std::map<int64_t, std::vector<study::AccuracyRow>> cache;
    auto it = cache.find(n);
    if (it == cache.end()) {
        study::StudyOptions o;
        o.sizes = {n};
        it = cache.emplace(n, study::runEstimatorStudy(o, study::defaultMethods())).first;
    }
    for (const auto& r : it->second)
        if (r.noise == noise && r.method == method && r.where == where) return r;
    throw std::runtime_error("no study row " + method);
}
}  // namespace

TEST(Gradient, MarschnerLobbAccuracyReproducesTheReferenceFigures) {
    // The reference figures (docs/benchmarks/estimators.md) at the grid points within 0.05 of
    // the 0.5 isosurface on 64^3 (cd6 7.0, Sobel 8.7, uniform 11.6, 4th order 2.8 deg; 1%
    // noise: 12.0, 9.6, -, 11.5; 3%: 27.4, 15.0, -, 29.5). Ours keep three voxels from the
    // faces, hence small differences. Bounds: the measured values (in comments) plus ~3%: the
    // computation is deterministic, so a change beyond that is a change of an estimator or of the
    // study.
    struct Case {
        double noise;
        const char* method;
        double meanDeg;
    };
    const Case cases[] = {
        {0, "cd6", 7.05},   {0, "cd27", 8.8},     {0, "box27", 11.7},  {0, "cd4", 2.83},   // 6.85 8.54 11.36 2.74
        {0.01, "cd6", 12.35}, {0.01, "cd27", 9.8}, {0.01, "cd4", 12.0},                    // 11.98 9.52 11.63
        {0.03, "cd6", 28.35}, {0.03, "cd27", 15.3}, {0.03, "cd4", 30.55},                  // 27.52 14.82 29.65
    };
    for (const Case& c : cases) {
        const auto& r = studyRow(64, c.noise, c.method, "grid");
        std::printf("ML 64^3 noise %.2f %-6s: %zu points, mean %.3f p95 %.3f deg, |g| rel %.4f\n",
                    c.noise, c.method, r.count, r.meanDeg, r.p95Deg, r.meanRel);
        ASSERT_GT(r.count, 10000u);
        EXPECT_LE(r.meanDeg, c.meanDeg) << c.method << " noise " << c.noise;
        EXPECT_GE(r.meanDeg, 0.9 * c.meanDeg) << c.method << " noise " << c.noise;
    }
    // The two regimes pull in opposite directions: cd6 beats Sobel on the clean signal and
    // loses to it as soon as there is noise.
    EXPECT_LT(studyRow(64, 0, "cd6", "grid").meanDeg, studyRow(64, 0, "cd27", "grid").meanDeg);
    for (double noise : {0.01, 0.03})
        EXPECT_LT(studyRow(64, noise, "cd27", "grid").meanDeg, studyRow(64, noise, "cd6", "grid").meanDeg);
}

TEST(Gradient, AdaptiveBeatsEveryEstimatorOfThePaperInBothRegimes) {
    // The claim of docs/benchmarks/estimators.md's table: at 64^3, clean and with 1% and 3% noise,
    // at grid points and along rays, no estimator of the paper has a smaller mean angular error
    // than the adaptive one (whose noise level is estimated from the data).
    for (double noise : {0.0, 0.01, 0.03})
        for (const char* where : {"grid", "rays"}) {
            const auto& ours = studyRow(64, noise, "adaptive", where);
            for (const auto& m : study::defaultMethods()) {
                if (m.origin != "paper") continue;
                const auto& theirs = studyRow(64, noise, m.name, where);
                std::printf("noise %.2f %s: adaptive %.3f vs %s %.3f deg\n", noise, where,
                            ours.meanDeg, m.name.c_str(), theirs.meanDeg);
                EXPECT_LT(ours.meanDeg, theirs.meanDeg) << m.name << " noise " << noise << " " << where;
            }
        }
}

TEST(Gradient, AdaptiveNoiseTablesMatchTheirWeights) {
    // DIFF_GAIN2 drives the adaptive test; it must be what ALONG and ACROSS imply.
    using namespace gradient_detail;
    for (int a = 0; a < CANDIDATES; ++a)
        for (int b = 0; b < CANDIDATES; ++b) {
            double sum = 0;
            for (int x = 0; x < 7; ++x)
                for (int y = 0; y < 7; ++y)
                    for (int z = 0; z < 7; ++z) {
                        const double d = ALONG[a][x] * ACROSS[a][y] * ACROSS[a][z] -
                                         ALONG[b][x] * ACROSS[b][y] * ACROSS[b][z];
                        sum += d * d;
                    }
            EXPECT_NEAR(DIFF_GAIN2[a][b], sum, 1e-12) << a << " " << b;
        }
    // Each candidate is a derivative: sum of offset * weight along is 1, smoothing sums to 1.
    for (int a = 0; a < CANDIDATES; ++a) {
        double moment = 0, mass = 0;
        for (int x = 0; x < 7; ++x) moment += (x - 3) * ALONG[a][x], mass += ACROSS[a][x];
        EXPECT_NEAR(moment, 1.0, 1e-15) << a;
        EXPECT_NEAR(mass, 1.0, 1e-15) << a;
    }
}

TEST(Gradient, NoiseEstimatorFindsTheNoiseLevelAndIgnoresPadding) {
    // Marschner-Lobb 64^3 with Gaussian noise of known sigma, the lower quarter replaced by
    // constant padding (as CT air outside the field of view): the estimate must be within 5%
    // of sigma, and essentially zero on the clean signal.
    const int64_t n = 64;
    for (double sigma : {0.0, 0.003, 0.01, 0.03}) {
        std::mt19937 rng(7);
        std::normal_distribution<double> noise(0.0, sigma > 0 ? sigma : 1.0);
        NoiseEstimator est({n, n, n});
        std::vector<float> plane(size_t(n * n));
        const double h = 2.0 / double(n - 1);
        for (int64_t k = 0; k < n; ++k) {
            for (int64_t j = 0; j < n; ++j)
                for (int64_t i = 0; i < n; ++i) {
                    double v = synth::marschnerLobb(-1 + h * i, -1 + h * j, -1 + h * k);
                    if (sigma > 0) v += noise(rng);
                    plane[size_t(j * n + i)] = k < n / 4 ? -2000.0f : float(v);
                }
            est.push(plane.data());
        }
        std::printf("noise %.3f: estimate %.6f from %zu stencils\n", sigma, est.sigma(), est.samples());
        if (sigma > 0)
            EXPECT_NEAR(est.sigma(), sigma, 0.05 * sigma);
        else
            EXPECT_LT(est.sigma(), 1e-5);
        // Interior stencils centred on z = 15..62 touch the signal; those below are padding.
        EXPECT_EQ(est.samples(), size_t((n - 2) * (n - 2) * 48));
    }
    NoiseEstimator flat({8, 8, 8});
    std::vector<float> constant(64, 5.0f);
    for (int k = 0; k < 8; ++k) flat.push(constant.data());
    EXPECT_EQ(flat.sigma(), 0.0);  // no informative stencil: no noise claimed
}

TEST(Gradient, AnalyticGradientsOfTheTestVolumesMatchFiniteDifferences) {
    // The sweep's references shade with these: they must be the derivatives of the signals.
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(-0.9, 0.9);
    const double h = 2.0 / 63, e = 1e-6;
    for (int t = 0; t < 2000; ++t) {
        const double x = u(rng), y = u(rng), z = u(rng);
        const auto ml = synth::marschnerLobbGradient(x, y, z);
        const auto sp = synth::spheresGradient(x, y, z, h);
        const double fd[2][3] = {
            {(synth::marschnerLobb(x + e, y, z) - synth::marschnerLobb(x - e, y, z)) / (2 * e),
             (synth::marschnerLobb(x, y + e, z) - synth::marschnerLobb(x, y - e, z)) / (2 * e),
             (synth::marschnerLobb(x, y, z + e) - synth::marschnerLobb(x, y, z - e)) / (2 * e)},
            {(synth::spheres(x + e, y, z, h) - synth::spheres(x - e, y, z, h)) / (2 * e),
             (synth::spheres(x, y + e, z, h) - synth::spheres(x, y - e, z, h)) / (2 * e),
             (synth::spheres(x, y, z + e, h) - synth::spheres(x, y, z - e, h)) / (2 * e)}};
        for (int a = 0; a < 3; ++a) {
            EXPECT_NEAR(ml[size_t(a)], fd[0][a], 1e-5 * (1 + std::fabs(fd[0][a])));
            // The spheres' max switches balls on a measure-zero set: skip where it does.
            if (std::fabs(sp[size_t(a)] - fd[1][a]) > 1e-3 * (1 + std::fabs(fd[1][a]))) {
                const double v = synth::spheres(x, y, z, h);
                EXPECT_TRUE(v < 1e-5) << x << " " << y << " " << z;  // the background cutoff
            }
        }
    }
}
