// The CPU reference renderer against closed-form expectations.
#include "TestSupport.h"

#include "converters/Convert.h"
#include "reference/ReferenceRenderer.h"
#include "render/Geometry.h"
#include "synth/Phantom.h"

#include <cmath>

using namespace volcast;

namespace {

std::filesystem::path makeStore(const test::TempDir& dir, const std::string& name,
                                std::array<int64_t, 3> dims, synth::VoxelFunction f,
                                std::array<double, 3> spacing = {1, 1, 1}) {
    auto src = synth::makeFunctionSource(dims, spacing, DType::Float32, std::move(f), name);
    ConvertOptions o;
    o.brickSize = 8;
    o.chunkBricks = {2, 2, 2};
    o.background.reset();
    const auto path = dir / (name + ".volcast");
    convertToStore(*src, path, o);
    return path;
}

TransferFunction constantTf(double alpha, bool shaded) {
    const std::string shading = shaded ? R"("phong", "ambient": 0.2, "diffuse": 0.7, "specular": 0.3, "shininess": 16)"
                                       : R"("none")";
    return parseTransferFunction(
        R"({"type": "data", "data": {"points": [{"x": 0, "rgba": [1, 0.5, 0.25, )" +
            std::to_string(alpha) + R"(]}]}, "shading": {"model": )" + shading + "}}",
        "test TF");
}

/// An orthographic camera looking along +y through the box centre of a dims^3 unit-spacing
/// volume, covering exactly the box's x-z extent.
Camera frontal(const std::array<int64_t, 3>& dims) {
    Camera c;
    const double cx = (double(dims[0]) - 1) / 2, cz = (double(dims[2]) - 1) / 2;
    c.eye = {cx, -100, cz};
    c.target = {cx, 0, cz};
    c.up = {0, 0, 1};
    c.orthographicWidth = double(dims[0]);
    return c;
}

}  // namespace

TEST(ReferenceRenderer, CompositingAndOpacityCorrectionMatchTheClosedForm) {
    test::TempDir dir;
    const std::array<int64_t, 3> dims{12, 20, 12};
    const auto store = makeStore(dir, "uniform", dims, [](int64_t, int64_t, int64_t) { return 1.0; });
    store::StoreReader reader(store);
    const double alpha = 0.05;
    for (double step : {1.0, 0.5, 0.3}) {
        RenderSettings s;
        s.lod = 0;  // full resolution
        s.width = s.height = 8;
        s.camera = frontal(dims);
        s.stepVoxels = step;
        s.ertThreshold = 1.0;
        const Image img = renderReference(reader, constantTf(alpha, false), s);
        // The ray crosses y in [-0.5, 19.5] (t from the eye at y = -100); samples at t = k*step.
        const double t0 = 99.5, t1 = 119.5;
        const double n = std::floor(t1 / step) - std::ceil(t0 / step) + 1;
        const double expected = 1 - std::pow(1 - alpha, n * step);
        const float* p = img.pixel(4, 4);
        EXPECT_NEAR(p[3], expected, /*maxAbsError=*/1e-6) << "step " << step;
        EXPECT_NEAR(p[0], expected * 1.0, 1e-6);   // premultiplied colour
        EXPECT_NEAR(p[1], expected * 0.5, 1e-6);
        // Opacity correction: ~ the continuous answer 1 - (1 - a)^20 whatever the step.
        EXPECT_NEAR(p[3], 1 - std::pow(1 - alpha, 20.0), 0.02);
    }
}

TEST(ReferenceRenderer, FlatRegionsShadeWithoutNaN) {
    test::TempDir dir;
    const std::array<int64_t, 3> dims{10, 10, 10};
    const auto store = makeStore(dir, "flat", dims, [](int64_t, int64_t, int64_t) { return 3.0; });
    store::StoreReader reader(store);
    for (GradientMode g : {GradientMode::DynamicCd6, GradientMode::Spherical}) {
        RenderSettings s;
        s.lod = 0;  // full resolution
        s.width = s.height = 16;
        s.camera = frontal(dims);
        s.gradient = g;
        const Image img = renderReference(reader, constantTf(0.1, true), s);
        checkFinite(img, "flat volume");
        // Zero gradient: shading fades out, the colour is the unshaded TF colour.
        const float* p = img.pixel(8, 8);
        EXPECT_NEAR(p[0] / p[3], 1.0, 1e-6) << toString(g);
        EXPECT_NEAR(p[1] / p[3], 0.5, 1e-6) << toString(g);
    }
}

TEST(ReferenceRenderer, HeadOnSurfaceGetsFullDiffuseAndSpecular) {
    // A linear ramp along -y (values rise towards the viewer's side), an opaque data TF: the
    // first sample is fully lit (normal towards the eye: n.l = 1, R.v = 1).
    test::TempDir dir;
    const std::array<int64_t, 3> dims{10, 10, 10};
    const auto store = makeStore(dir, "ramp", dims,
                                 [](int64_t, int64_t j, int64_t) { return 10.0 - double(j); });
    store::StoreReader reader(store);
    RenderSettings s;
    s.lod = 0;  // full resolution
    s.width = s.height = 8;
    s.camera = frontal(dims);
    s.ertThreshold = 0.5;
    const Image img = renderReference(reader, constantTf(1.0, true), s);
    const float* p = img.pixel(4, 4);
    EXPECT_NEAR(p[3], 1.0, 1e-9);
    EXPECT_NEAR(p[0], 1.0 * (0.2 + 0.7) + 0.3, 1e-6);
    EXPECT_NEAR(p[2], 0.25 * (0.2 + 0.7) + 0.3, 1e-6);
}

TEST(ReferenceRenderer, SphericalEstimatorIsExactOnLinearFields) {
    for (int n : {16, 64, 1024}) {
        const SphericalStencil st = makeSphericalStencil(n, 1.5);
        EXPECT_FALSE(st.rankDeficient) << n;
        // For V = g.x the estimate inverse * sum(2 r (g.pos) pos) must return g.
        const Vec3d g{0.3, -1.2, 2.0};
        Vec3d sum{};
        for (const Vec3d& d : st.directions) {
            const double diff = 2 * 1.5 * (g[0] * d[0] + g[1] * d[1] + g[2] * d[2]);
            for (int a = 0; a < 3; ++a) sum[size_t(a)] += diff * d[size_t(a)];
        }
        for (int r = 0; r < 3; ++r) {
            const double e = st.inverse[size_t(r * 3)] * sum[0] +
                             st.inverse[size_t(r * 3 + 1)] * sum[1] +
                             st.inverse[size_t(r * 3 + 2)] * sum[2];
            EXPECT_NEAR(e, g[size_t(r)], 1e-9) << "n " << n;
        }
    }
    // n = 2 and 4 give one and two directions, and for n = 8 eq. 3 puts all four on the z
    // axis (sin(2 i pi sqrt(2/8)) = sin(i pi) = 0): none can span 3D.
    EXPECT_TRUE(makeSphericalStencil(2, 1.0).rankDeficient);
    EXPECT_TRUE(makeSphericalStencil(4, 1.0).rankDeficient);
    EXPECT_TRUE(makeSphericalStencil(8, 1.0).rankDeficient);
}

TEST(ReferenceRenderer, JitterIsDeterministicAndKeepsTheClosedForm) {
    double sum = 0;
    for (int y = 0; y < 64; ++y)
        for (int x = 0; x < 64; ++x) {
            const double j = jitterOffset(x, y);
            ASSERT_GE(j, 0.0);
            ASSERT_LT(j, 1.0);
            EXPECT_EQ(j, jitterOffset(x, y));
            sum += j;
        }
    EXPECT_NEAR(sum / 4096, 0.5, 0.02);  // spread over [0, 1), not clustered
    test::TempDir dir;
    const std::array<int64_t, 3> dims{12, 20, 12};
    const auto store = makeStore(dir, "uniform", dims, [](int64_t, int64_t, int64_t) { return 1.0; });
    store::StoreReader reader(store);
    RenderSettings s;
    s.lod = 0;  // full resolution
    s.width = s.height = 8;
    s.camera = frontal(dims);
    s.stepVoxels = 0.7;
    s.ertThreshold = 1.0;
    s.jitter = true;
    const Image img = renderReference(reader, constantTf(0.05, false), s);
    for (int px : {1, 4, 6}) {
        const double j = jitterOffset(px, 4), t0 = 99.5, t1 = 119.5;
        const double n = std::floor(t1 / 0.7 - j) - std::ceil(t0 / 0.7 - j) + 1;
        EXPECT_NEAR(img.pixel(px, 4)[3], 1 - std::pow(0.95, n * 0.7), 1e-6) << px;
    }
}

TEST(Curvature, RegularisedEq7IsPlainAboveTheFlatMagnitudeAndFlatBelowIt) {
    // Gradients pointing away from (0, -10, 0), seen from the origin at d = 1: along x the
    // two are (+-1, 10), at cosine 99 / 101; along y and z they are parallel.
    const auto circle = [](double scale) {
        return [scale](const Vec3d& q) { return Vec3d{scale * q[0], scale * (q[1] + 10), 0.0}; };
    };
    const Vec3d p{0, 0, 0};
    const double plain = std::sqrt(std::pow(99.0 / 101.0, 2) + 2);
    EXPECT_NEAR(curvatureEq7(circle(1), p, 1, 0.0), plain, 1e-12);
    // |g| = 10 per unit scale: eps far below leaves it, far above flattens it to sqrt(3).
    EXPECT_NEAR(curvatureEq7(circle(1e3), p, 1, 1e-2), plain, 1e-9);
    EXPECT_NEAR(curvatureEq7(circle(1e-6), p, 1, 1.0), std::sqrt(3.0), 1e-9);
    // A vanishing gradient counts as flat with eps = 0, and without NaN.
    EXPECT_EQ(curvatureEq7([](const Vec3d&) { return Vec3d{0, 0, 0}; }, p, 1, 0.0), std::sqrt(3.0));
    const auto oneSided = [](const Vec3d& q) { return q[0] > 0 ? Vec3d{1, 0, 0} : Vec3d{0, 0, 0}; };
    EXPECT_EQ(curvatureEq7(oneSided, p, 1, 0.0), std::sqrt(3.0));
    // Half-way: perpendicular gradients of magnitude eps have the cosine (0 + eps^2) / (2 eps^2).
    const double e = 3;
    const auto perpendicular = [e](const Vec3d& q) { return q[0] > 0 ? Vec3d{e, 0, 0} : Vec3d{0, e, 0}; };
    EXPECT_NEAR(curvatureEq7(perpendicular, p, 1, e), std::sqrt(0.25 + 1 + 1), 1e-12);
    // Huge magnitudes stay finite and plain.
    EXPECT_NEAR(curvatureEq7(circle(1e30), p, 1, 1.0), plain, 1e-9);
    // Conditioning: where the gradients nearly vanish, a change dg of one of them moves each
    // cosine by at most about 2 |dg| / eps (plain eq. 7 turns it over).
    const double eps = 5, dg = 1e-3;
    for (int t = 0; t < 50; ++t) {
        const Vec3d g0{std::cos(t), std::sin(t * 1.7), std::sin(t * 0.3)};  // |g| ~ 1 << eps
        const auto field = [&](double shift) {
            return [&, shift](const Vec3d& q) {
                return q[0] > 0 ? Vec3d{g0[0] + shift, g0[1], g0[2]} : Vec3d{-g0[1], g0[0], g0[2]};
            };
        };
        const double k0 = curvatureEq7(field(0), p, 1, eps), k1 = curvatureEq7(field(dg), p, 1, eps);
        EXPECT_LE(std::fabs(k1 - k0), 2 * dg / eps * std::sqrt(3.0)) << t;
    }
}
