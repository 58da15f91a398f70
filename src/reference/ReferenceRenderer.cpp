#include "reference/ReferenceRenderer.h"

#include "core/Error.h"
#include "render/Geometry.h"
#include "render/StoreTransferFunction.h"
#include "stream/Lod.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>

namespace volcast {
namespace {

using store::Channel;

double norm(const Vec3d& a) { return std::sqrt(dot(a, a)); }

/// One level of a store, dense, with the maps between index and world space.
struct Volume {
    store::Index3 dims{};
    std::vector<float> density, gradientMagnitude, gradient;
    Affine indexToWorld{}, worldToIndex{};
    std::array<double, 3> spacing{};
    double gradientScale = 1;  ///< a gradient magnitude far below any in the data (shading)
    double curvatureFlatBelow = 0;  ///< eq. 7's eps (TransferFunction.h)

    double voxel(int64_t i, int64_t j, int64_t k) const {
        i = std::clamp<int64_t>(i, 0, dims[0] - 1);
        j = std::clamp<int64_t>(j, 0, dims[1] - 1);
        k = std::clamp<int64_t>(k, 0, dims[2] - 1);
        return density[size_t(i + dims[0] * (j + dims[1] * k))];
    }
    /// Trilinear interpolation of a channel with @p Comps components at index position @p p,
    /// as nested lerps (x, then y, then z): exact for constant data, unlike a weighted sum.
    template <int Comps>
    std::array<double, Comps> trilinear(const std::vector<float>& data, const Vec3d& p) const {
        const double fx = std::floor(p[0]), fy = std::floor(p[1]), fz = std::floor(p[2]);
        const double wx = p[0] - fx, wy = p[1] - fy, wz = p[2] - fz;
        auto at = [&](int dx, int dy, int dz, int q) {
            const int64_t i = std::clamp<int64_t>(int64_t(fx) + dx, 0, dims[0] - 1);
            const int64_t j = std::clamp<int64_t>(int64_t(fy) + dy, 0, dims[1] - 1);
            const int64_t k = std::clamp<int64_t>(int64_t(fz) + dz, 0, dims[2] - 1);
            return double(data[size_t(i + dims[0] * (j + dims[1] * k)) * Comps + size_t(q)]);
        };
        auto lerp = [](double a, double b, double t) { return a + t * (b - a); };
        std::array<double, Comps> out{};
        for (int q = 0; q < Comps; ++q) {
            const double c00 = lerp(at(0, 0, 0, q), at(1, 0, 0, q), wx);
            const double c10 = lerp(at(0, 1, 0, q), at(1, 1, 0, q), wx);
            const double c01 = lerp(at(0, 0, 1, q), at(1, 0, 1, q), wx);
            const double c11 = lerp(at(0, 1, 1, q), at(1, 1, 1, q), wx);
            out[size_t(q)] = lerp(lerp(c00, c10, wy), lerp(c01, c11, wy), wz);
        }
        return out;
    }
    double value(const Vec3d& p) const { return trilinear<1>(density, p)[0]; }
};

class RayCaster {
public:
    RayCaster(const Volume& v, const TransferFunction& tf, const RenderSettings& s,
              const RaySampling& sampling, const WorldGradient& exact)
        : mV(v), mTf(tf), mS(s), mSampling(sampling), mExact(exact) {
        if (s.gradient == GradientMode::Spherical)
            mSphere = makeSphericalStencil(s.sphereSamples, s.sphereRadius);
    }

    /// World-space gradient at index position p.
    Vec3d gradient(const Vec3d& p) const {
        if (mExact) return mExact(transformPoint(mV.indexToWorld, p));
        Vec3d gi{};
        switch (mS.gradient) {
        case GradientMode::PrecomputedCd6:
        case GradientMode::PrecomputedCd27:
        case GradientMode::PrecomputedAdaptive: {
            // The stored gradient is per mm along each index axis: back to index units.
            const auto g = mV.trilinear<3>(mV.gradient, p);
            for (int a = 0; a < 3; ++a) gi[size_t(a)] = g[size_t(a)] * mV.spacing[size_t(a)];
            break;
        }
        case GradientMode::DynamicCd6: {
            const double d = mS.gradientDistance;
            for (int a = 0; a < 3; ++a) {
                Vec3d hi = p, lo = p;
                hi[size_t(a)] += d;
                lo[size_t(a)] -= d;
                gi[size_t(a)] = (mV.value(hi) - mV.value(lo)) / (2 * d);
            }
            break;
        }
        case GradientMode::Spherical: {
            gi = sphericalGradient(mSphere, mS.sphereRadius, p,
                                   [&](const Vec3d& q) { return mV.value(q); });
            break;
        }
        }
        return transformCovector(mV.worldToIndex, gi);
    }

    /// Eq. 7, regularised below the flat-gradient magnitude (TransferFunction.h).
    double curvature(const Vec3d& p) const {
        return curvatureEq7([&](const Vec3d& q) { return gradient(q); }, p, mTf.curvature.distance,
                            mV.curvatureFlatBelow);
    }

    /// Straight RGBA of the sample at index position @p p seen along world direction @p dir.
    Rgba shade(const Vec3d& p, const Vec3d& dir) const {
        const bool needGradient = mTf.usesGradient();
        Vec3d g{};
        double gmag = 0;
        if (needGradient) {
            g = gradient(p);
            gmag = precomputedEstimator(mS.gradient) && !mExact
                       ? mV.trilinear<1>(mV.gradientMagnitude, p)[0]
                       : norm(g);
        }
        const double k = mTf.usesCurvature() ? curvature(p) : 0.0;
        Rgba c = mTf.classify(mV.value(p), gmag, k);
        if (!mTf.usesShading() || c.a <= 0) return c;
        const ShadingParams& sh = mTf.shading;
        const double gl = norm(g);
        // Shading fades to unshaded where the gradient vanishes (no NaN normals, no speckles).
        const double eps = mV.gradientScale;
        const double w = gl * gl / (gl * gl + eps * eps);
        if (w <= 0) return c;
        Vec3d n{g[0] / gl, g[1] / gl, g[2] / gl};
        const Vec3d v{-dir[0], -dir[1], -dir[2]};  // headlight: light from the eye
        if (dot(n, v) < 0) n = {-n[0], -n[1], -n[2]};
        const double diffuse = std::max(dot(n, v), 0.0);
        double specular = 0;
        if (sh.model == ShadingParams::Model::Phong) {
            // R = 2 (n.l) n - l with l = v, so R.v = 2 (n.v)^2 - 1.
            specular = std::pow(std::max(2 * diffuse * diffuse - 1, 0.0), sh.shininess);
        } else if (sh.model == ShadingParams::Model::BlinnPhong) {
            specular = std::pow(diffuse, sh.shininess);  // h = normalize(l + v) = v
        }
        const double lit = sh.ambient + sh.diffuse * diffuse;
        c.r = w * (c.r * lit + sh.specular * specular) + (1 - w) * c.r;
        c.g = w * (c.g * lit + sh.specular * specular) + (1 - w) * c.g;
        c.b = w * (c.b * lit + sh.specular * specular) + (1 - w) * c.b;
        return c;
    }

    /// Composites one pixel; returns premultiplied RGBA over the background. Samples are taken
    /// in world space, s mm along the camera ray, and each is carried into index space by the
    /// full world-to-index map; the box test alone uses the index-space ray (its parameter is
    /// the same world distance s).
    std::array<double, 4> pixel(int px, int py, int64_t& samples) const {
        const Ray ray = cameraRay(mS.camera, mS.width, mS.height, px, py);
        const Vec3d o = transformPoint(mV.worldToIndex, ray.origin);
        const Vec3d d = transformVector(mV.worldToIndex, ray.direction);  // index units per mm
        double acc[4] = {0, 0, 0, 0};
        double s0, s1;
        const Vec3d lo{-0.5, -0.5, -0.5};
        const Vec3d hi{double(mV.dims[0]) - 0.5, double(mV.dims[1]) - 0.5,
                       double(mV.dims[2]) - 0.5};
        if (intersectBox(o, d, lo, hi, s0, s1)) {
            const double step = mSampling.stepMm;
            const double j = mS.jitter ? jitterOffset(px, py) : 0.0;
            const SampleSpan span = sampleSpan(s0, s1, step, j);
            for (int64_t i = 0; i < span.count; ++i) {
                const double s = (span.first + double(i) + j) * step;
                const Vec3d w{ray.origin[0] + s * ray.direction[0], ray.origin[1] + s * ray.direction[1],
                              ray.origin[2] + s * ray.direction[2]};
                const Vec3d p = transformPoint(mV.worldToIndex, w);
                ++samples;
                const Rgba c = shade(p, ray.direction);
                if (c.a <= 0) continue;
                const double a = 1 - std::pow(1 - std::min(c.a, 1.0), mSampling.exponent);
                const double wt = (1 - acc[3]) * a;
                acc[0] += wt * c.r;
                acc[1] += wt * c.g;
                acc[2] += wt * c.b;
                acc[3] += wt;
                if (acc[3] >= mS.ertThreshold) break;
            }
        }
        const auto& bg = mS.background;
        const double rest = 1 - acc[3];
        return {acc[0] + rest * bg[0] * bg[3], acc[1] + rest * bg[1] * bg[3],
                acc[2] + rest * bg[2] * bg[3], acc[3] + rest * bg[3]};
    }

private:
    const Volume& mV;
    const TransferFunction& mTf;
    const RenderSettings& mS;
    SphericalStencil mSphere;
    RaySampling mSampling;  ///< world step and opacity correction (RenderSettings.h)
    const WorldGradient& mExact;  ///< ground-truth gradients, or empty
};

}  // namespace

Image renderReference(store::StoreReader& store, const TransferFunction& transfer,
                      const RenderSettings& settings, RenderStats* stats,
                      const WorldGradient& exactGradient) {
    const auto start = std::chrono::steady_clock::now();
    const store::StoreManifest& m = store.manifest();
    const TransferFunction tf = bindToStore(transfer, m);
    const int level =
        stream::chooseLevel(settings.camera, settings.width, settings.height, m, settings.lod);
    const store::LevelInfo& info = m.levels[size_t(level)];
    Volume v;
    v.dims = info.layout.dims;
    v.spacing = info.spacingMm;
    v.indexToWorld = info.indexToWorld;
    v.worldToIndex = inverseAffine(v.indexToWorld);
    v.density = store.readLevel(level, Channel::Density);
    const bool precomputed = precomputedEstimator(settings.gradient) != nullptr && !exactGradient;
    const bool needGradient = tf.usesGradient();
    if (precomputed && needGradient) {
        requireStoredGradient(settings.gradient, tf, m, store.folder().string());
        v.gradient = store.readLevel(level, Channel::Gradient);
        v.gradientMagnitude = store.readLevel(level, Channel::GradientMagnitude);
    }
    v.curvatureFlatBelow = tf.curvature.flatBelow.value_or(info.gradientMagnitudeMedian());
    v.gradientScale = shadingEpsilon(
        info.gradientMagnitudeRange[1],
        std::max(std::fabs(m.valueRange[0]), std::fabs(m.valueRange[1])),
        std::min({info.spacingMm[0], info.spacingMm[1], info.spacingMm[2]}));

    // The contract's lengths (RenderSettings.h), worked out here from the level-0 map rather
    // than through raySampling: the oracle shares the definition, not the GPU path's code.
    const Affine& level0 = m.levels[0].indexToWorld;
    double shortestEdgeMm = INFINITY;
    for (size_t c = 0; c < 3; ++c)
        shortestEdgeMm = std::min(shortestEdgeMm, std::hypot(level0[c], level0[4 + c], level0[8 + c]));
    RaySampling sampling;
    sampling.stepMm = settings.stepVoxels * shortestEdgeMm * std::pow(2.0, level);
    sampling.exponent = settings.opacityCorrection
                            ? sampling.stepMm / tf.unitDistanceMm.value_or(shortestEdgeMm)
                            : 1.0;
    RayCaster r(v, tf, settings, sampling, exactGradient);
    Image image;
    image.width = settings.width;
    image.height = settings.height;
    image.rgba.assign(size_t(settings.width) * size_t(settings.height) * 4, 0.0f);
    std::atomic<int64_t> samples{0};
    tbb::parallel_for(0, settings.height, [&](int y) {
        int64_t rowSamples = 0;
        for (int x = 0; x < settings.width; ++x) {
            const auto p = r.pixel(x, y, rowSamples);
            for (int c = 0; c < 4; ++c) image.pixel(x, y)[c] = float(p[size_t(c)]);
        }
        samples += rowSamples;
    });
    if (stats) {
        *stats = RenderStats{};
        stats->backend = "reference";
        stats->device = "cpu";
        stats->samples = samples;
        stats->level = level;
        stats->totalMs =
            std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start)
                .count();
    }
    return image;
}

ReferenceRenderer::ReferenceRenderer(store::StoreReader& store, const TransferFunction& tf,
                                     const RenderSettings& settings, WorldGradient exactGradient)
    : mStore(store), mTf(tf), mSettings(settings), mExact(std::move(exactGradient)) {}

Image ReferenceRenderer::render(const Camera& camera, RenderStats* stats) {
    RenderSettings s = mSettings;
    s.camera = camera;
    return renderReference(mStore, mTf, s, stats, mExact);
}

}  // namespace volcast
