// The Vulkan ray caster against the CPU reference (lavapipe in CI), and its residency rules.
#include "TestSupport.h"

#include "converters/Convert.h"
#include "reference/ReferenceRenderer.h"
#include "synth/Phantom.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"

#include <cmath>
#include <numbers>

using namespace volcast;

namespace {

/// One Vulkan context for the suite, with validation on when the layer is installed; every
/// test checks that no validation error was reported.
vk::Context& context() {
    static vk::Context c(vk::DeviceChoice{}, /*validation=*/true);
    return c;
}

std::filesystem::path sheppLoganStore(const std::filesystem::path& dir, int brickSize,
                                      bool storeGradient) {
    auto src = synth::makeSheppLogan(64);
    ConvertOptions o;
    o.background = -1000.0;
    o.brickSize = brickSize;
    o.chunkBricks = {2, 2, 2};
    o.storeGradient = storeGradient;
    const auto path = dir / ("phantom-" + std::to_string(brickSize) + ".volcast");
    if (!std::filesystem::exists(path)) convertToStore(*src, path, o);
    return path;
}

RenderSettings settings(const store::StoreManifest&, GradientMode g) {
    RenderSettings s;
    s.width = s.height = 96;
    s.camera = orbitCamera({0, 0, 0}, 346, 30, 20, 1.0);
    s.gradient = g;
    s.stepVoxels = 0.5;
    return s;
}

const char* SKIN_BONE = R"({"type": "thresholded", "threshold": 300,
  "data": {"points": [{"x": 300, "rgba": [0.9, 0.85, 0.75, 0.0]}, {"x": 1000, "rgba": [1, 1, 0.95, 0.8]}]},
  "gradient": {"points": [{"x": 0, "rgba": [0.9, 0.6, 0.5, 0.0]}, {"x": 400, "rgba": [0.9, 0.6, 0.5, 0.3]}]},
  "shading": {"model": "phong", "ambient": 0.25, "diffuse": 0.7, "specular": 0.25, "shininess": 24}})";

}  // namespace

TEST(Vulkan, MatchesTheReferenceForEveryEstimator) {
    test::TempDir dir;
    const auto storePath = sheppLoganStore(dir.path(), 16, true);
    store::StoreReader reader(storePath);
    const TransferFunction tf = parseTransferFunction(SKIN_BONE, "skin-bone");
    for (GradientMode g : {GradientMode::PrecomputedCd6, GradientMode::DynamicCd6,
                           GradientMode::Spherical}) {
        const RenderSettings s = settings(reader.manifest(), g);
        vk::GpuStats stats;
        const Image gpu = vk::renderVulkan(context(), reader, tf, s, &stats);
        const Image ref = renderReference(reader, tf, s);
        const ImageDifference d = compareImages(gpu, ref);
        std::printf("%s: rmse %.3g max %.3g, %lld samples\n", toString(g), d.rmse, d.maxAbs,
                    (long long)stats.samples);
        // Float sampling and a 4096-entry LUT against double and the exact TF.
        EXPECT_LT(d.rmse, 1e-4) << toString(g);
        EXPECT_LT(d.maxAbs, 1e-2) << toString(g) << " at " << d.worstX << "," << d.worstY;
        EXPECT_GT(stats.samples, 0);
    }
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Vulkan, BrickSizeDoesNotShow) {
    // With the in-shader filter the weights are exact in float whatever the bricking, so the
    // images must be identical; the texture unit may quantise weights (bounded separately).
    test::TempDir dir;
    const TransferFunction tf = parseTransferFunction(SKIN_BONE, "skin-bone");
    store::StoreReader r8(sheppLoganStore(dir.path(), 8, true));
    store::StoreReader r32(sheppLoganStore(dir.path(), 32, true));
    for (GradientMode g : {GradientMode::PrecomputedCd6, GradientMode::DynamicCd6,
                           GradientMode::Spherical}) {
        RenderSettings s = settings(r8.manifest(), g);
        const ImageDifference d = compareImages(vk::renderVulkan(context(), r8, tf, s),
                                                vk::renderVulkan(context(), r32, tf, s));
        // Exact for the estimators on the voxel grid; the spherical sum differs by float
        // round-off (measured 8e-7), far below any seam.
        EXPECT_LE(d.maxAbs, g == GradientMode::Spherical ? 1e-5 : 0.0)
            << toString(g) << " seam at " << d.worstX << "," << d.worstY;
        s.filter = TextureFilter::Hardware;
        const ImageDifference h = compareImages(vk::renderVulkan(context(), r8, tf, s),
                                                vk::renderVulkan(context(), r32, tf, s));
        std::printf("%s hardware filter, brick 8 vs 32: max %.3g rmse %.3g\n", toString(g),
                    h.maxAbs, h.rmse);
        EXPECT_LT(h.rmse, 1e-4) << toString(g);
    }
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Vulkan, InvisibleAndConstantBricksAreNeverUploaded) {
    // A bone ball in soft tissue inside air: under a bone-only TF the tissue far from the ball
    // is invisible, and so are its neighbours, so it is never uploaded.
    test::TempDir dir;
    auto src = synth::makeFunctionSource({96, 96, 96}, {1, 1, 1}, DType::Int16,
                                         [](int64_t i, int64_t j, int64_t k) {
                                             const double r = std::hypot(i - 48.0, j - 48.0, k - 48.0);
                                             if (i < 24) return -1000.0;  // air slab
                                             return r < 9 ? 1000.0 : 20.0;
                                         },
                                         "ball");
    ConvertOptions o;
    o.background = -1000.0;
    o.brickSize = 8;
    convertToStore(*src, dir / "ball.volcast", o);
    store::StoreReader reader(dir / "ball.volcast");
    const TransferFunction bone = parseTransferFunction(
        R"({"type": "data", "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]}, {"x": 1000, "rgba": [1, 1, 1, 1]}]},
            "shading": {"model": "none"}})",
        "bone");
    RenderSettings s;
    s.width = s.height = 64;
    s.camera = orbitCamera({47.5, 47.5, 47.5}, 166, 20, 10, 1.0);
    vk::GpuStats stats;
    const Image gpu = vk::renderVulkan(context(), reader, bone, s, &stats);
    EXPECT_EQ(stats.bricks, 12 * 12 * 12);
    // Air fills bricks bx = 0..2, but bx = 2 holds the gradient at the tissue's face (not
    // empty) and bx = 1 neighbours it: only the plane bx = 0 is constant.
    EXPECT_EQ(stats.bricksConstant, 12 * 12);
    // The ball (bricks 4..7 per axis) reaches bone in bricks 3..8 through their aprons; one
    // more ring is resident for gradient stencils: at most 8^3, nothing far from the ball.
    EXPECT_LE(stats.bricksResident, 8 * 8 * 8);
    EXPECT_GT(stats.bricksTransparent, 1000);
    EXPECT_LT(stats.bricksRead, stats.bricks / 2);
    const ImageDifference d = compareImages(gpu, renderReference(reader, bone, s));
    EXPECT_LT(d.maxAbs, 1e-4);
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}
