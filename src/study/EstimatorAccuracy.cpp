#include "study/EstimatorAccuracy.h"

#include "classify/Gradient.h"
#include "core/Error.h"
#include "render/Geometry.h"
#include "synth/Phantom.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <numbers>
#include <random>

namespace volcast::study {
namespace {

using G3 = std::array<double, 3>;

double seconds() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
        .count();
}

/// Trilinear interpolation at index position p of an n^3 grid, clamped to the edge: calls
/// add(weight, i, j, k) for the eight corners.
template <typename Add>
void trilinearCorners(int64_t n, const G3& p, const Add& add) {
    int64_t b[3];
    double f[3];
    for (int a = 0; a < 3; ++a) {
        const double c = std::clamp(p[size_t(a)], 0.0, double(n - 1));
        b[a] = std::min<int64_t>(int64_t(c), n - 2);
        f[a] = c - double(b[a]);
    }
    for (int c = 0; c < 8; ++c) {
        const int dx = c & 1, dy = (c >> 1) & 1, dz = c >> 2;
        add((dx ? f[0] : 1 - f[0]) * (dy ? f[1] : 1 - f[1]) * (dz ? f[2] : 1 - f[2]), b[0] + dx,
            b[1] + dy, b[2] + dz);
    }
}

/// n^3 samples of the signal over [-1, 1]^3: coordinate -1 + h * index.
struct Grid {
    int64_t n = 0;
    double h = 0;
    std::vector<float> v;
    float at(int64_t i, int64_t j, int64_t k) const {
        i = std::clamp<int64_t>(i, 0, n - 1), j = std::clamp<int64_t>(j, 0, n - 1),
        k = std::clamp<int64_t>(k, 0, n - 1);
        return v[size_t(i + n * (j + n * k))];
    }
    /// Trilinear reconstruction at index position p, clamped to the edge.
    double value(const G3& p) const {
        double s = 0;
        trilinearCorners(n, p, [&](double w, int64_t i, int64_t j, int64_t k) { s += w * double(at(i, j, k)); });
        return s;
    }
};

G3 analyticGradient(const Grid& g, const G3& p) {
    return synth::marschnerLobbGradient(-1 + g.h * p[0], -1 + g.h * p[1], -1 + g.h * p[2]);
}

/// Precomputed gradients (per unit of the [-1, 1] coordinates) at every grid point.
struct GradientGrid {
    int64_t n = 0;
    std::vector<float> g;  ///< 3 per voxel
    G3 at(int64_t i, int64_t j, int64_t k) const {
        const size_t o = 3 * size_t(i + n * (j + n * k));
        return {g[o], g[o + 1], g[o + 2]};
    }
    G3 trilinear(const G3& p) const {
        G3 s{};
        trilinearCorners(n, p, [&](double w, int64_t i, int64_t j, int64_t k) {
            const G3 v = at(i, j, k);
            for (int a = 0; a < 3; ++a) s[size_t(a)] += w * v[size_t(a)];
        });
        return s;
    }
};

/// 3x3x3 uniform weights: the least-squares plane through the 27 neighbours (orientation).
G3 box27(const Grid& g, int64_t i, int64_t j, int64_t k) {
    G3 s{};
    for (int c = -1; c <= 1; ++c)
        for (int b = -1; b <= 1; ++b)
            for (int a = -1; a <= 1; ++a) {
                const double f = g.at(i + a, j + b, k + c);
                s[0] += a * f, s[1] += b * f, s[2] += c * f;
            }
    return {s[0] / 18, s[1] / 18, s[2] / 18};  // sum of a^2 over the cube = 18
}

/// 4th-order central differences (-1 8 0 -8 1) / 12 (orientation).
G3 cd4(const Grid& g, int64_t i, int64_t j, int64_t k) {
    auto d = [](double m2, double m1, double p1, double p2) { return (m2 - 8 * m1 + 8 * p1 - p2) / 12; };
    return {d(g.at(i - 2, j, k), g.at(i - 1, j, k), g.at(i + 1, j, k), g.at(i + 2, j, k)),
            d(g.at(i, j - 2, k), g.at(i, j - 1, k), g.at(i, j + 1, k), g.at(i, j + 2, k)),
            d(g.at(i, j, k - 2), g.at(i, j, k - 1), g.at(i, j, k + 1), g.at(i, j, k + 2))};
}

GradientGrid precompute(const Grid& g, const MethodSpec& m, double noiseSigma) {
    GradientGrid out;
    out.n = g.n;
    out.g.resize(3 * g.v.size());
    const std::array<int64_t, 3> dims{g.n, g.n, g.n};
    const std::array<double, 3> perUnit{1 / g.h, 1 / g.h, 1 / g.h};
    auto fetch = [&](int64_t i, int64_t j, int64_t k) { return g.v[size_t(i + g.n * (j + g.n * k))]; };
    for (int64_t k = 0; k < g.n; ++k)
        for (int64_t j = 0; j < g.n; ++j)
            for (int64_t i = 0; i < g.n; ++i) {
                G3 d{};
                switch (m.method) {
                case Method::Cd6:
                case Method::Cd27:
                case Method::Adaptive: {
                    const GradientEstimator e = m.method == Method::Cd6    ? GradientEstimator::Cd6
                                                : m.method == Method::Cd27 ? GradientEstimator::Cd27
                                                                           : GradientEstimator::Adaptive;
                    const auto f = estimateGradient(e, fetch, i, j, k, dims, perUnit, noiseSigma);
                    d = {f[0], f[1], f[2]};
                    break;
                }
                case Method::Box27: d = box27(g, i, j, k); break;
                case Method::Cd4: d = cd4(g, i, j, k); break;
                default: CHECK(false);
                }
                if (m.method == Method::Box27 || m.method == Method::Cd4)
                    for (double& c : d) c /= g.h;
                const size_t o = 3 * size_t(i + g.n * (j + g.n * k));
                for (int a = 0; a < 3; ++a) out.g[o + size_t(a)] = float(d[size_t(a)]);
            }
    return out;
}

/// One method ready to evaluate anywhere (index positions), per unit coordinates.
struct Evaluator {
    const Grid& grid;
    const MethodSpec& m;
    GradientGrid pre;
    SphericalStencil sphere;
    G3 operator()(const G3& p) const {
        if (m.precomputed()) return pre.trilinear(p);
        G3 gi{};
        if (m.method == Method::Dynamic) {
            for (int a = 0; a < 3; ++a) {
                G3 hi = p, lo = p;
                hi[size_t(a)] += m.distance;
                lo[size_t(a)] -= m.distance;
                gi[size_t(a)] = (grid.value(hi) - grid.value(lo)) / (2 * m.distance);
            }
        } else {
            gi = sphericalGradient(sphere, m.radius, p, [&](const G3& q) { return grid.value(q); });
        }
        return {gi[0] / grid.h, gi[1] / grid.h, gi[2] / grid.h};
    }
};

double norm(const G3& a) { return std::sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

double mean(const std::vector<double>& v) {
    double s = 0;
    for (double x : v) s += x;
    return v.empty() ? 0 : s / double(v.size());
}
double percentile(std::vector<double> v, double q) {
    if (v.empty()) return 0;
    auto at = v.begin() + long(q * double(v.size() - 1));
    std::nth_element(v.begin(), at, v.end());
    return *at;
}

/// The clean Marschner-Lobb signal on an n^3 grid.
Grid marschnerLobbGrid(int64_t n) {
    Grid clean;
    clean.n = n;
    clean.h = 2.0 / double(n - 1);
    clean.v.resize(size_t(n * n * n));
    for (int64_t k = 0; k < n; ++k)
        for (int64_t j = 0; j < n; ++j)
            for (int64_t i = 0; i < n; ++i)
                clean.v[size_t(i + n * (j + n * k))] = float(synth::marschnerLobb(
                    -1 + clean.h * double(i), -1 + clean.h * double(j), -1 + clean.h * double(k)));
    return clean;
}

/// Whether index position @p p is at least 3 voxels from every face of an n^3 grid.
bool awayFromFaces(const G3& p, int64_t n) {
    for (double c : p)
        if (c < 3 || c > double(n - 4)) return false;
    return true;
}

/// Whether the clean analytic signal at index position @p p is within @p band of 0.5.
bool inBand(const Grid& clean, const G3& p, double band) {
    const double v =
        synth::marschnerLobb(-1 + clean.h * p[0], -1 + clean.h * p[1], -1 + clean.h * p[2]);
    return std::fabs(v - 0.5) <= band;
}

/// The grid points 3 voxels from every face in the band.
std::vector<G3> bandGridPoints(const Grid& clean, double band) {
    const int64_t n = clean.n;
    std::vector<G3> points;
    for (int64_t k = 3; k <= n - 4; ++k)
        for (int64_t j = 3; j <= n - 4; ++j)
            for (int64_t i = 3; i <= n - 4; ++i)
                if (const G3 p{double(i), double(j), double(k)}; inBand(clean, p, band))
                    points.push_back(p);
    return points;
}

/// Samples at 0.5-voxel steps with a random phase along n^2 / 2 random rays, kept when 3
/// voxels from every face and in the band.
std::vector<G3> bandRayPoints(const Grid& clean, double band, uint32_t seed) {
    const int64_t n = clean.n;
    std::vector<G3> points;
    std::mt19937 rng(seed);
    std::normal_distribution<double> gauss;
    std::uniform_real_distribution<double> uni(0, 1);
    const double c = 0.5 * double(n - 1), reach = 0.5 * double(n) * std::sqrt(3.0);
    for (int64_t r = 0; r < n * n / 2; ++r) {
        G3 dir{gauss(rng), gauss(rng), gauss(rng)};
        const double len = norm(dir);
        for (double& x : dir) x /= len;
        // An origin in the plane through the centre perpendicular to the ray.
        G3 q{gauss(rng), gauss(rng), gauss(rng)};
        const double along = q[0] * dir[0] + q[1] * dir[1] + q[2] * dir[2];
        for (int a = 0; a < 3; ++a) q[size_t(a)] -= along * dir[size_t(a)];
        const double qn = norm(q), rad = reach * std::sqrt(uni(rng));
        const double phase = uni(rng);
        for (double t = -reach + 0.5 * phase; t < reach; t += 0.5) {
            G3 p;
            for (int a = 0; a < 3; ++a)
                p[size_t(a)] = c + rad * q[size_t(a)] / qn + t * dir[size_t(a)];
            if (awayFromFaces(p, n) && inBand(clean, p, band)) points.push_back(p);
        }
    }
    return points;
}

/// @p clean with N(0, noise) added to every voxel (unchanged for noise 0).
Grid withNoise(const Grid& clean, double noise, uint32_t seed) {
    Grid g = clean;
    if (noise > 0) {
        std::mt19937 rng(seed);
        std::normal_distribution<double> gauss(0.0, noise);
        for (float& v : g.v) v = float(double(v) + gauss(rng));
    }
    return g;
}

/// The noise level NoiseEstimator finds in @p g (what the adaptive estimator is given).
double estimatedSigma(const Grid& g) {
    const int64_t n = g.n;
    NoiseEstimator estimator({n, n, n});
    for (int64_t k = 0; k < n; ++k) estimator.push(g.v.data() + k * n * n);
    return estimator.sigma();
}

/// Precomputes the gradients or builds the stencil @p eval's method needs; the cost of the
/// precomputation per voxel (ns), 0 for on-the-fly methods.
double prepare(Evaluator& eval, double sigma) {
    const MethodSpec& m = eval.m;
    double precomputeNs = 0;
    if (m.precomputed()) {
        const double t0 = seconds();
        eval.pre = precompute(eval.grid, m, sigma);
        precomputeNs = (seconds() - t0) * 1e9 / double(eval.grid.v.size());
    } else if (m.method == Method::Spherical) {
        eval.sphere = makeSphericalStencil(m.samples, m.radius);
    }
    return precomputeNs;
}

/// The angle, magnitude and curvature errors of @p estimates at @p points into @p row.
void measureErrors(AccuracyRow& row, const Evaluator& eval, const std::vector<G3>& points,
                   const std::vector<G3>& estimates, double curvatureDistance) {
    const Grid& g = eval.grid;
    std::vector<double> angles, rel, curv;
    for (size_t i = 0; i < points.size(); ++i) {
        const G3 a = analyticGradient(g, points[i]), d = estimates[i];
        const double na = norm(a), nd = norm(d);
        if (na < 1e-9 || nd < 1e-12) continue;
        const double c = (a[0] * d[0] + a[1] * d[1] + a[2] * d[2]) / (na * nd);
        angles.push_back(std::acos(std::clamp(c, -1.0, 1.0)) * 180 / std::numbers::pi);
        rel.push_back(std::fabs(nd - na) / na);
        // Plain eq. 7 (eps 0): the estimators' own curvature error.
        const double kt = curvatureEq7([&](const G3& p) { return analyticGradient(g, p); },
                                       points[i], curvatureDistance, 0.0);
        const double ke = curvatureEq7(eval, points[i], curvatureDistance, 0.0);
        curv.push_back(std::fabs(ke - kt));
    }
    row.meanDeg = mean(angles);
    row.p95Deg = percentile(angles, 0.95);
    row.maxDeg = angles.empty() ? 0 : *std::max_element(angles.begin(), angles.end());
    row.meanRel = mean(rel);
    row.p95Rel = percentile(rel, 0.95);
    row.curvatureMeanAbs = mean(curv);
    row.curvatureP95Abs = percentile(curv, 0.95);
}

/// The row of @p eval's method at @p points (noise, estimatedNoise and where left to the
/// caller).
AccuracyRow measure(const Evaluator& eval, const std::vector<G3>& points, double precomputeNs,
                    double curvatureDistance) {
    const MethodSpec& m = eval.m;
    AccuracyRow row;
    row.method = m.name;
    row.origin = m.origin;
    row.size = eval.grid.n;
    row.count = points.size();
    row.fetchesPerSample = m.fetchesPerSample();
    std::vector<G3> estimates(points.size());
    const double t0 = seconds();
    for (size_t i = 0; i < points.size(); ++i) estimates[i] = eval(points[i]);
    row.nsPerEstimate = m.precomputed()
                            ? precomputeNs
                            : (seconds() - t0) * 1e9 / double(std::max<size_t>(points.size(), 1));
    measureErrors(row, eval, points, estimates, curvatureDistance);
    return row;
}

}  // namespace

int MethodSpec::fetchesPerSample() const {
    switch (method) {
    case Method::Dynamic: return 6;
    case Method::Spherical: return samples;
    default: return 1;
    }
}

std::vector<MethodSpec> defaultMethods() {
    std::vector<MethodSpec> m;
    m.push_back({"cd6", Method::Cd6, 1, 0, 0, "paper"});
    m.push_back({"cd27", Method::Cd27, 1, 0, 0, "paper"});
    for (double d : {0.5, 1.0, 2.0})
        m.push_back({d == 0.5 ? "dynamic d=0.5" : d == 1 ? "dynamic d=1" : "dynamic d=2",
                     Method::Dynamic, d, 0, 0, "paper"});
    m.push_back({"spherical n=16 r=1", Method::Spherical, 1, 16, 1, "paper"});
    m.push_back({"spherical n=32 r=2", Method::Spherical, 1, 32, 2, "paper"});
    m.push_back({"box27", Method::Box27, 1, 0, 0, "orientation"});
    m.push_back({"cd4", Method::Cd4, 1, 0, 0, "orientation"});
    m.push_back({"adaptive", Method::Adaptive, 1, 0, 0, "ours"});
    return m;
}

std::vector<AccuracyRow> runEstimatorStudy(const StudyOptions& o,
                                           const std::vector<MethodSpec>& methods) {
    std::vector<AccuracyRow> rows;
    for (int64_t n : o.sizes) {
        if (n < 8) fail(ErrorCategory::Usage, "estimator study: size ", n, " is below 8");
        const Grid clean = marschnerLobbGrid(n);
        // The points, chosen on the clean analytic signal; 3 voxels from every face.
        const std::vector<G3> gridPoints = bandGridPoints(clean, o.band);
        const std::vector<G3> rayPoints = bandRayPoints(clean, o.band, o.seed + uint32_t(n));
        for (double noise : o.noise) {
            const Grid g = withNoise(clean, noise, o.seed);
            const double sigma = estimatedSigma(g);
            for (const MethodSpec& m : methods) {
                Evaluator eval{g, m, {}, {}};
                const double precomputeNs = prepare(eval, sigma);
                for (const bool onRays : {false, true}) {
                    AccuracyRow row = measure(eval, onRays ? rayPoints : gridPoints, precomputeNs,
                                              o.curvatureDistance);
                    row.noise = noise;
                    row.estimatedNoise = sigma;
                    row.where = onRays ? "rays" : "grid";
                    rows.push_back(row);
                }
            }
        }
    }
    return rows;
}

}  // namespace volcast::study
