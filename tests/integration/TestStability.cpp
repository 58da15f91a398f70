// Numerical stability: extreme values, spacings, estimator parameters, steps,
// positions and degenerate shapes. Each case renders on the GPU and with the double
// reference and requires a finite image within the GPU-vs-reference bounds of TestVulkan
// (rmse < 1e-4, max < 1e-2 on linear RGBA) unless the case says why it differs.
#include "TestSupport.h"
#include "VulkanSupport.h"

#include "converters/Convert.h"
#include "core/Error.h"
#include "reference/ReferenceRenderer.h"
#include "render/Geometry.h"
#include "synth/Phantom.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"

#include <cmath>
#include <cstdio>
#include <limits>

using namespace volcast;

namespace {

vk::Context& context() { return test::vulkanContext(); }

std::string num(double v) {
    char b[64];
    std::snprintf(b, sizeof b, "%.17g", v);
    return b;
}

/// A data TF ramping from transparent at @p lo to @p alpha at @p hi, optionally Phong shaded.
std::string dataTf(double lo, double hi, bool shaded, double alpha = 0.6) {
    return R"({"type": "data", "data": {"points": [{"x": )" + num(lo) +
           R"(, "rgba": [0.9, 0.7, 0.5, 0]}, {"x": )" + num(hi) + R"(, "rgba": [1, 0.9, 0.8, )" +
           num(alpha) + R"(]}]}, "shading": {"model": ")" + (shaded ? "phong" : "none") + R"("}})";
}

/// The paper's thresholded TF over values [lo, hi] and gradient magnitudes up to @p g.
std::string thresholdedTf(double lo, double hi, double g) {
    return R"({"type": "thresholded", "threshold": )" + num((lo + hi) / 2) +
           R"(, "data": {"points": [{"x": )" + num(lo) + R"(, "rgba": [1, 1, 1, 0]}, {"x": )" + num(hi) +
           R"(, "rgba": [1, 1, 1, 0.7]}]}, "gradient": {"points": [{"x": 0, "rgba": [0.9, 0.6, 0.5, 0.05]}, {"x": )" +
           num(g) + R"(, "rgba": [0.9, 0.6, 0.5, 0.4]}]}})";
}

std::string curvatureTf(double lo, double hi, double g) {
    return R"({"type": "curvature", "data": {"points": [{"x": )" + num(lo) +
           R"(, "rgba": [1, 1, 1, 0.02]}, {"x": )" + num(hi) + R"(, "rgba": [1, 1, 1, 0.5]}]},
           "gradient": {"points": [{"x": 0, "rgba": [1, 0.8, 0.7, 0.1]}, {"x": )" + num(g) +
           R"(, "rgba": [1, 0.8, 0.7, 0.5]}]}, "weights": {"data": 1, "gradient": 0.5, "curvature": 1},
           "curvature": {"distance": 1}})";
}

struct Case {
    Case(std::string n, VolumeInfo i, synth::VoxelFunction fn, std::string t,
         std::optional<double> bg = std::nullopt)
        : name(std::move(n)), info(std::move(i)), f(std::move(fn)), tf(std::move(t)), background(bg) {}
    std::string name;
    VolumeInfo info;
    synth::VoxelFunction f;
    std::string tf;
    std::optional<double> background;  ///< unset: a dense store
    GradientMode gradient = GradientMode::DynamicCd6;
    int size = 32;
    double step = 0.5;
    double zoom = 1.0;
    double rmse = 1e-4, maxAbs = 1e-2;
    std::function<void(RenderSettings&)> adjust;
    NanPolicy nan = NanPolicy::Error;
};

/// The orbit camera framing @p info's world box.
Camera frame(const VolumeInfo& info, double azimuth, double elevation, double zoom) {
    Affine m{};
    for (int r = 0; r < 3; ++r) {
        for (int c = 0; c < 3; ++c) m[size_t(4 * r + c)] = info.direction[size_t(3 * r + c)] * info.spacingMm[size_t(c)];
        m[size_t(4 * r + 3)] = info.originMm[size_t(r)];
    }
    m[15] = 1;
    const Vec3d lo = transformPoint(m, {-0.5, -0.5, -0.5});
    const Vec3d hi = transformPoint(m, {double(info.dims[0]) - 0.5, double(info.dims[1]) - 0.5,
                                        double(info.dims[2]) - 0.5});
    const Vec3d c{(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, (lo[2] + hi[2]) / 2};
    const double d = std::hypot(hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]);
    return orbitCamera(c, d, azimuth, elevation, zoom);
}

void run(const Case& c, bool storeGradient = false) {
    SCOPED_TRACE(c.name);
    test::TempDir dir;
    auto src = synth::makeFunctionSource(c.info, c.f);
    ConvertOptions o;
    o.background = c.background;
    o.brickSize = 8;
    o.storeGradient = storeGradient;
    o.nanPolicy = c.nan;
    convertToStore(*src, dir / "v.volcast", o);
    store::StoreReader reader(dir / "v.volcast");
    const TransferFunction tf = parseTransferFunction(c.tf, c.name);
    RenderSettings s;
    s.lod = 0;  // full resolution
    s.width = s.height = c.size;
    s.camera = frame(c.info, 30, 20, c.zoom);
    s.gradient = c.gradient;
    s.stepVoxels = c.step;
    if (c.adjust) c.adjust(s);
    RenderStats st;
    const Image gpu = vk::renderVulkan(context(), reader, tf, s, &st);
    const Image ref = renderReference(reader, tf, s);
    EXPECT_NO_THROW(checkFinite(gpu, c.name + " (vulkan)"));
    EXPECT_NO_THROW(checkFinite(ref, c.name + " (reference)"));
    const ImageDifference d = compareImages(gpu, ref);
    double peak = 0;
    for (float v : ref.rgba) peak = std::max(peak, double(v));
    std::printf("%-28s rmse %.3g max %.3g (reference peak %.3g, %lld samples)\n", c.name.c_str(),
                d.rmse, d.maxAbs, peak, (long long)st.samples);
    EXPECT_LT(d.rmse, c.rmse) << "worst at " << d.worstX << "," << d.worstY;
    EXPECT_LT(d.maxAbs, c.maxAbs) << "worst at " << d.worstX << "," << d.worstY;
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

VolumeInfo cube(int64_t n, DType t, double spacing = 1.0) {
    VolumeInfo i;
    i.dims = {n, n, n};
    i.spacingMm = {spacing, spacing, spacing};
    i.dtype = t;
    i.source = "stability";
    return i;
}

/// Marschner-Lobb on [-1, 1]^3 sampled on an n^3 grid, scaled by @p scale.
synth::VoxelFunction ml(int64_t n, double scale) {
    return [=](int64_t i, int64_t j, int64_t k) {
        auto x = [n](int64_t v) { return 2.0 * double(v) / double(n - 1) - 1.0; };
        return scale * synth::marschnerLobb(x(i), x(j), x(k));
    };
}

}  // namespace

TEST(Stability, ConstantVolumesStayFiniteAndUnshadedWhereTheGradientVanishes) {
    const auto flat = [](int64_t, int64_t, int64_t) { return 500.0; };
    for (const std::string& tf : {dataTf(0, 1000, true), thresholdedTf(0, 1000, 100), curvatureTf(0, 1000, 100)})
        for (GradientMode g : {GradientMode::DynamicCd6, GradientMode::Spherical}) {
            Case c{std::string("constant ") + toString(g), cube(24, DType::Float32), flat, tf};
            c.gradient = g;
            run(c);
        }
    Case p{"constant precomputed", cube(24, DType::Float32), flat, thresholdedTf(0, 1000, 100)};
    p.gradient = GradientMode::PrecomputedCd6;
    run(p, true);
}

TEST(Stability, TinyAndHugeFloatValues) {
    // ML scaled to 1e-30 and 1e30: gradients of 1e-31 and 1e31 per mm, whose squares underflow
    // and overflow in float.
    for (double scale : {1e-30, 1e30}) {
        Case c{"ml x " + num(scale), cube(24, DType::Float32), ml(24, scale), dataTf(0.4 * scale, 0.6 * scale, true)};
        run(c);
        Case t{"ml x " + num(scale) + " thresholded", cube(24, DType::Float32), ml(24, scale),
               thresholdedTf(0.4 * scale, 0.6 * scale, 0.5 * scale)};
        run(t);
        Case k{"ml x " + num(scale) + " curvature", cube(24, DType::Float32), ml(24, scale),
               curvatureTf(0.4 * scale, 0.6 * scale, 0.5 * scale)};
        run(k);
    }
}

TEST(Stability, FullIntegerRangesAndASpike) {
    const auto ramp = [](double lo, double hi) {
        return [=](int64_t i, int64_t j, int64_t k) {
            const double t = double(i + j + k) / double(3 * 23);
            return std::round(lo + t * (hi - lo));
        };
    };
    run({"int16 full range", cube(24, DType::Int16), ramp(-32768, 32767), dataTf(-32768, 32767, true, 0.2)});
    run({"uint16 full range", cube(24, DType::UInt16), ramp(0, 65535), dataTf(0, 65535, true, 0.2)});
    run({"int32 full range", cube(24, DType::Int32), ramp(-2147483648.0, 2147483647.0),
         dataTf(-2147483648.0, 2147483647.0, true, 0.2)});
    Case spike{"single spike voxel", cube(24, DType::Float32),
               [](int64_t i, int64_t j, int64_t k) { return i == 11 && j == 12 && k == 13 ? 1e4 : 0.0; },
               dataTf(0, 1e4, true, 1.0), 0.0};
    run(spike);
}

TEST(Stability, ExtremeAndAnisotropicSpacing) {
    for (double s : {1e-4, 1e4}) {
        Case c{"spacing " + num(s), cube(24, DType::Float32, s), ml(24, 1.0), thresholdedTf(0.4, 0.6, 0.3 / s)};
        run(c);
    }
    VolumeInfo aniso = cube(24, DType::Float32);
    aniso.dims = {24, 24, 6};
    aniso.spacingMm = {0.5, 0.5, 10};  // 1:20
    run({"anisotropy 1:20", aniso, ml(24, 1.0), thresholdedTf(0.4, 0.6, 0.3)});
}

TEST(Stability, EstimatorParameterExtremes) {
    const std::string tf = thresholdedTf(0.4, 0.6, 0.3);
    // d = 1e-3 voxel, the floor of --gradient-distance: below it float cancellation dominates.
    for (double d : {1e-3, 4.0}) {
        Case c{"dynamic d " + num(d), cube(24, DType::Float32), ml(24, 1.0), tf};
        c.adjust = [d](RenderSettings& s) { s.gradientDistance = d; };
        run(c);
    }
    for (int n : {2, 6, 1024}) {
        Case c{"spherical n " + std::to_string(n), cube(16, DType::Float32), ml(16, 1.0), tf};
        c.gradient = GradientMode::Spherical;
        c.size = n > 100 ? 12 : 32;
        c.adjust = [n](RenderSettings& s) { s.sphereSamples = n; };
        run(c);
    }
}

TEST(Stability, TinyAndLargeSteps) {
    Case tiny{"step 1e-3", cube(8, DType::Float32), ml(8, 1.0), dataTf(0.3, 0.7, true, 0.9)};
    tiny.size = 12;
    tiny.step = 1e-3;
    run(tiny);
    Case large{"step 16", cube(24, DType::Float32), ml(24, 1.0), dataTf(0.3, 0.7, true, 0.9)};
    large.step = 16;
    run(large);
    // A faint TF at a tiny step along long rays: 32768 samples of opacity 1.6e-6 each, where
    // the plain float form of the opacity correction was 3% off (0.0013 here).
    VolumeInfo column = cube(16, DType::Float32);
    column.dims = {16, 16, 512};
    Case faint{"faint, step 1/64, 512 voxels", column, [](int64_t, int64_t, int64_t) { return 100.0; },
               dataTf(0, 200, false, 2e-4)};
    faint.size = 8;
    faint.step = 1.0 / 64;
    faint.rmse = 2e-5;
    faint.maxAbs = 5e-5;
    faint.adjust = [](RenderSettings& s) {
        s.camera.eye = {7.5, 7.5, -50};
        s.camera.target = {7.5, 7.5, 600};
        s.camera.up = {0, 1, 0};
        s.camera.orthographicWidth = 12;
    };
    run(faint);
}

TEST(Stability, FarFromTheOriginAndAwkwardCameras) {
    VolumeInfo far = cube(24, DType::Float32);
    far.originMm = {1e6, -1e6, 1e6};
    run({"origin 1e6 mm", far, ml(24, 1.0), thresholdedTf(0.4, 0.6, 0.3)});
    const VolumeInfo v = cube(24, DType::Float32);
    const std::string tf = thresholdedTf(0.4, 0.6, 0.3);
    // Orthographic along z with rays exactly on voxel centres and on brick boundaries (x, y =
    // 7.5, 15.5: between bricks of 8).
    Case axis{"orthographic along z", v, ml(24, 1.0), tf};
    axis.size = 48;
    axis.adjust = [](RenderSettings& s) {
        s.camera.eye = {11.5, 11.5, -50};
        s.camera.target = {11.5, 11.5, 0};
        s.camera.up = {0, 1, 0};
        s.camera.orthographicWidth = 24;  // pixel centres at -0.25 + 0.5 i: voxel centres and faces
    };
    run(axis);
    Case onFace{"eye on a face", v, ml(24, 1.0), tf};
    onFace.adjust = [](RenderSettings& s) {
        s.camera.eye = {11.5, -0.5, 11.5};
        s.camera.target = {11.5, 23, 11.5};
        s.camera.fovYDeg = 90;
    };
    run(onFace);
    Case onBoundary{"eye on brick corner", v, ml(24, 1.0), tf};
    onBoundary.adjust = [](RenderSettings& s) {
        s.camera.eye = {7.5, 7.5, 7.5};  // inside, on the corner shared by eight bricks
        s.camera.target = {20, 20, 20};
        s.camera.fovYDeg = 100;
    };
    run(onBoundary);
}

TEST(Stability, DegenerateShapes) {
    VolumeInfo line = cube(1, DType::Float32);
    line.dims = {1, 1, 40};
    const auto wave = [](int64_t, int64_t, int64_t k) { return 0.5 + 0.5 * std::sin(0.3 * double(k)); };
    run({"1x1x40", line, wave, dataTf(0.2, 1.0, true, 0.9)});
    VolumeInfo one = cube(1, DType::Float32);
    run({"single voxel", one, [](int64_t, int64_t, int64_t) { return 1.0; }, dataTf(0, 1, true, 0.9)});
    VolumeInfo slice = cube(24, DType::Float32);
    slice.dims = {24, 24, 1};
    run({"single slice", slice, [](int64_t i, int64_t j, int64_t) { return double((i * j) % 7) / 6.0; },
         thresholdedTf(0.3, 0.8, 0.5)});
}

TEST(Stability, NanAndInfVoxelsBecomeBackgroundEndToEnd) {
    Case c{"nan and inf voxels", cube(24, DType::Float32),
           [](int64_t i, int64_t j, int64_t k) {
               if ((i + 2 * j + 3 * k) % 17 == 0) return std::numeric_limits<double>::quiet_NaN();
               if ((i + j + k) % 23 == 0) return std::numeric_limits<double>::infinity();
               return synth::marschnerLobb(i / 11.5 - 1, j / 11.5 - 1, k / 11.5 - 1);
           },
           thresholdedTf(0.4, 0.6, 0.3), 0.0};
    c.nan = NanPolicy::Background;
    run(c);
}
