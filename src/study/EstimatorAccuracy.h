#pragma once
/// @file EstimatorAccuracy.h
/// The estimator accuracy study: every gradient estimator against the analytic
/// gradient of the Marschner-Lobb signal (f_M = 6, alpha = 0.25 on [-1, 1]^3), clean and
/// with Gaussian noise, at grid points and at sample positions along rays, with the cost of
/// each estimate and the error of eq. 7's curvature built on it.
///
/// What is measured where (docs/benchmarks/estimators.md's tables come from here):
///  - Points: grid points, or samples at 0.5-voxel steps with a random phase along random
///    rays, kept when the clean signal is within `band` of the 0.5 isosurface (where a renderer
///    classifies and shades) and at least three voxels inside the volume (the estimators'
///    face rules are tested elsewhere).
///  - Precomputed estimators (cd6, cd27, adaptive, and the orientation-only box27 and cd4)
///    are evaluated at the grid points and trilinearly interpolated between them, as the
///    renderer fetches them; the on-the-fly ones (dynamic central differences at distance d,
///    spherical with n samples at radius r) run on the trilinear reconstruction, as the
///    shader does.
///  - Noise: N(0, sigma) per voxel from a fixed seed, sigma a fraction of the signal's range
///    [0, 1]; points are chosen on the clean signal, so every regime is measured at the same
///    places. The adaptive estimator gets the noise level estimateNoiseSigma finds in the
///    noisy grid (reported), not the true one.
///  - Curvature: eq. 7 (|(n(p + d e_a) . n(p - d e_a))_a| with n the normalised gradient)
///    from the estimator, against the same formula on the analytic gradient.
///  - Cost: texture fetches per ray sample in the shader (one for a precomputed gradient) and
///    the CPU time of one estimate here (per voxel at conversion for precomputed estimators,
///    per sample for on-the-fly ones).

#include <cstdint>
#include <string>
#include <vector>

namespace volcast::study {

enum class Method { Cd6, Cd27, Box27, Cd4, Adaptive, Dynamic, Spherical };

struct MethodSpec {
    std::string name;
    Method method = Method::Cd6;
    double distance = 1;  ///< dynamic: d (voxels)
    int samples = 16;     ///< spherical: n
    double radius = 1;    ///< spherical: r (voxels)
    /// paper: one of the paper's estimators; orientation: a classic for comparison; ours.
    std::string origin;
    bool precomputed() const { return method != Method::Dynamic && method != Method::Spherical; }
    int fetchesPerSample() const;  ///< shader texture fetches per ray sample
};

/// The paper's estimators (cd6, cd27, dynamic d = 0.5, 1, 2, spherical n = 16 r = 1 and
/// n = 32 r = 2), the orientation rows (box27 = 3x3x3 uniform regression, cd4) and ours
/// (adaptive).
std::vector<MethodSpec> defaultMethods();

struct StudyOptions {
    std::vector<int64_t> sizes{41, 64, 128};
    std::vector<double> noise{0.0, 0.01, 0.03};  ///< sigma as a fraction of the range
    double band = 0.05;
    double curvatureDistance = 1;  ///< eq. 7's d (voxels)
    uint32_t seed = 12345;
};

struct AccuracyRow {
    std::string method, origin;
    int64_t size = 0;
    double noise = 0;
    double estimatedNoise = 0;  ///< what the adaptive estimator was given
    std::string where;          ///< "grid" or "rays"
    size_t count = 0;
    double meanDeg = 0, p95Deg = 0, maxDeg = 0;
    double meanRel = 0, p95Rel = 0;          ///< | |g| - |g_true| | / |g_true|
    double curvatureMeanAbs = 0, curvatureP95Abs = 0;
    double nsPerEstimate = 0;
    int fetchesPerSample = 0;
};

/// Runs every method on every size and noise level; rows in the order size, noise, method,
/// grid then rays.
std::vector<AccuracyRow> runEstimatorStudy(const StudyOptions& options,
                                           const std::vector<MethodSpec>& methods);

}  // namespace volcast::study
