// The Vulkan ray caster against the CPU reference (lavapipe in CI), and its residency rules.
#include "TestSupport.h"
#include "VulkanSupport.h"

#include "converters/Convert.h"
#include "converters/raw/RawReader.h"
#include "reference/ReferenceRenderer.h"
#include "synth/Phantom.h"
#include "vk/VkContext.h"
#include "render/Geometry.h"
#include "vk/VkRenderer.h"

#include <cmath>
#include <numbers>

using namespace volcast;

namespace {

vk::Context& context() { return test::vulkanContext(); }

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
    s.lod = 0;  // full resolution
    s.width = s.height = 96;
    s.camera = orbitCamera({0, 0, 0}, 346, 30, 20, 1.0);
    s.gradient = g;
    s.stepVoxels = 0.5;
    // The exact filter, whatever the device (Auto takes lavapipe's texture unit, which rounds
    // coordinates differently in different atlas slots): the bounds below are the estimators'
    // and formats' own. Vulkan.AutoFilterTakesTheTextureUnitOnlyWhereItFiltersInFloat checks what Auto picks and costs.
    s.filter = TextureFilter::Shader;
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
        RenderStats stats;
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

TEST(Vulkan, DensityPackedWithTheGradientIsTheSameImage) {
    // A data TF with Phong over precomputed gradients reads no magnitude: the density rides in
    // the gradient atlas's fourth channel and there is no density atlas. A thresholded TF whose
    // threshold lies below every value classifies the same, but reads the magnitude, so it
    // keeps the two atlases: the images must agree to the bit (the exact filter in both).
    test::TempDir dir;
    store::StoreReader reader(sheppLoganStore(dir.path(), 16, true));
    const char* ramp = R"("data": {"points": [{"x": 300, "rgba": [1, 0.9, 0.8, 0]}, {"x": 1000, "rgba": [1, 1, 0.95, 0.8]}]},
        "shading": {"model": "phong", "ambient": 0.25, "diffuse": 0.7, "specular": 0.25, "shininess": 24})";
    const TransferFunction data = parseTransferFunction(std::string(R"({"type": "data", )") + ramp + "}", "data");
    const TransferFunction thresholded = parseTransferFunction(
        std::string(R"({"type": "thresholded", "threshold": -5000, "gradient": {"points": [{"x": 0, "rgba": [1, 0, 0, 1]}]}, )") +
            ramp + "}",
        "thresholded");
    const RenderSettings s = settings(reader.manifest(), GradientMode::PrecomputedCd6);
    RenderStats packed, separate;
    const Image a = vk::renderVulkan(context(), reader, data, s, &packed);
    const Image b = vk::renderVulkan(context(), reader, thresholded, s, &separate);
    EXPECT_EQ(compareImages(a, b).maxAbs, 0.0);
    EXPECT_GT(packed.samples, 0);
    // 16 bytes per texel of an 18^3 slot (16^3 and a one-voxel apron), against 20 unpacked.
    EXPECT_EQ(packed.atlasBytes, packed.atlasSlots * 16 * 18 * 18 * 18);
    EXPECT_EQ(separate.atlasBytes, separate.atlasSlots * 20 * 18 * 18 * 18);
    const ImageDifference d = compareImages(a, renderReference(reader, data, s));
    EXPECT_LT(d.rmse, 1e-4);
    EXPECT_LT(d.maxAbs, 1e-2);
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
        EXPECT_EQ(d.maxAbs, 0.0)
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
    s.lod = 0;  // the counts below are of the 12^3 bricks of level 0
    s.camera = orbitCamera({47.5, 47.5, 47.5}, 166, 20, 10, 1.0);
    RenderStats stats;
    const Image gpu = vk::renderVulkan(context(), reader, bone, s, &stats);
    EXPECT_EQ(stats.bricks, 12 * 12 * 12);
    // Air fills bricks bx = 0..2, but bx = 2 holds the gradient at the tissue's face (not
    // empty) and bx = 1 neighbours it: only the plane bx = 0 is constant.
    EXPECT_EQ(stats.bricksConstant, 12 * 12);
    // The ball (bricks 4..7 per axis) reaches bone in bricks 3..8 through their aprons: only
    // those can be uploaded; reading them needs one more ring for the aprons (8^3).
    EXPECT_LE(stats.bricksResident, 6 * 6 * 6);
    EXPECT_LE(stats.bricksUploaded, 6 * 6 * 6);
    EXPECT_GT(stats.bricksTransparent, 1000);
    EXPECT_LE(stats.bricksLoaded, 8 * 8 * 8);
    const ImageDifference d = compareImages(gpu, renderReference(reader, bone, s));
    EXPECT_LT(d.maxAbs, 1e-4);
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

namespace {
const char* TF_BY_KIND[] = {
    // data
    R"({"type": "data", "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]}, {"x": 1000, "rgba": [1, 0.9, 0.8, 0.7]}]}})",
    // gradient (eq. 4)
    R"({"type": "gradient", "gradient": {"points": [{"x": 50, "rgba": [0.2, 0.8, 0.3, 0]}, {"x": 400, "rgba": [0.2, 0.9, 0.3, 0.2]}]}})",
    // thresholded
    R"({"type": "thresholded", "threshold": 300,
        "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]}, {"x": 1000, "rgba": [1, 1, 1, 0.8]}]},
        "gradient": {"points": [{"x": 100, "rgba": [0.9, 0.6, 0.5, 0]}, {"x": 400, "rgba": [0.9, 0.6, 0.5, 0.3]}]}})",
    // 2d-weighted (eq. 5-6)
    R"({"type": "2d-weighted", "weights": {"data": 0.7, "gradient": 0.5},
        "data": {"points": [{"x": 0, "rgba": [0.8, 0.4, 0.4, 0]}, {"x": 40, "rgba": [0.8, 0.4, 0.4, 0.05]}, {"x": 1000, "rgba": [1, 1, 1, 0.6]}]},
        "gradient": {"points": [{"x": 100, "rgba": [0.3, 0.5, 1, 0]}, {"x": 500, "rgba": [0.3, 0.5, 1, 0.3]}]}})",
    // 2d-table (Kniss)
    R"({"type": "2d-table", "table": {"valueRange": [-1000, 1200], "gradientRange": [0, 600], "size": [3, 2],
        "rgba": [0, 0, 0, 0,  0.8, 0.5, 0.4, 0.05,  1, 1, 1, 0.6,
                 0, 0, 0, 0,  0.9, 0.6, 0.5, 0.3,   1, 1, 0.9, 0.9]}})",
    // curvature (eq. 7-8) with a decreasing map
    R"({"type": "curvature", "weights": {"data": 1, "gradient": 1, "curvature": 1},
        "curvature": {"distance": 1, "map": {"points": [{"x": 1.5, "rgba": [1, 1, 1, 1]}, {"x": 1.72, "rgba": [1, 1, 1, 0.2]}]}},
        "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]}, {"x": 1000, "rgba": [1, 1, 1, 0.6]}]},
        "gradient": {"points": [{"x": 100, "rgba": [0.9, 0.6, 0.5, 0]}, {"x": 400, "rgba": [0.9, 0.6, 0.5, 0.3]}]}})",
};
}  // namespace

TEST(Vulkan, EveryTransferFunctionKindMatchesTheReference) {
    test::TempDir dir;
    auto src = synth::makeSheppLogan(48);
    ConvertOptions o;
    o.background = -1000.0;
    o.brickSize = 16;
    o.storeGradient = true;
    o.estimator = GradientEstimator::Cd27;
    convertToStore(*src, dir / "cd27.volcast", o);
    o.estimator = GradientEstimator::Adaptive;
    convertToStore(*synth::makeSheppLogan(48), dir / "adaptive.volcast", o);
    store::StoreReader cd27(dir / "cd27.volcast"), adaptive(dir / "adaptive.volcast");
    store::StoreReader cd6(sheppLoganStore(dir.path(), 16, true));
    int kind = 0;
    for (const char* json : TF_BY_KIND) {
        TransferFunction tf = parseTransferFunction(json, "kind " + std::to_string(kind));
        for (GradientMode g : {GradientMode::PrecomputedCd6, GradientMode::PrecomputedCd27,
                               GradientMode::PrecomputedAdaptive, GradientMode::DynamicCd6,
                               GradientMode::Spherical}) {
            store::StoreReader& reader = g == GradientMode::PrecomputedCd27       ? cd27
                                         : g == GradientMode::PrecomputedAdaptive ? adaptive
                                                                                  : cd6;
            RenderSettings s = settings(reader.manifest(), g);
            s.width = s.height = 48;
            const Image gpu = vk::renderVulkan(context(), reader, tf, s);
            const Image ref = renderReference(reader, tf, s);
            const ImageDifference d = compareImages(gpu, ref);
            std::printf("%-12s %-16s rmse %.3g max %.3g\n", toString(tf.kind), toString(g), d.rmse,
                        d.maxAbs);
            EXPECT_LT(d.rmse, 1e-4) << toString(tf.kind) << " " << toString(g);
            EXPECT_LT(d.maxAbs, 1e-2) << toString(tf.kind) << " " << toString(g);
        }
        ++kind;
    }
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Vulkan, CameraEdgeCasesStayFiniteAndMatch) {
    test::TempDir dir;
    // Anisotropic spacing (1 x 1.5 x 4 mm) and an oblique, tilted frame (like a tilted gantry:
    // the slice axis is not perpendicular to the rows and columns), far from the origin.
    VolumeInfo info;
    info.dims = {40, 36, 20};
    info.spacingMm = {1.0, 1.5, 4.0};
    info.originMm = {1000, -2000, 500};
    const double a = 0.3, tilt = 0.25;
    info.direction = {std::cos(a), -std::sin(a), 0,  std::sin(a), std::cos(a), std::sin(tilt),
                      0, 0, std::cos(tilt)};
    info.dtype = DType::Float32;
    info.source = "oblique";
    auto src = synth::makeFunctionSource(info, [](int64_t i, int64_t j, int64_t k) {
        const double x = (i - 20) / 14.0, y = (j - 18) / 12.0, z = (k - 10) / 7.0;
        return 1000 * std::exp(-(x * x + y * y + z * z)) - 200;
    });
    ConvertOptions o;
    o.background.reset();
    o.brickSize = 8;
    convertToStore(*src, dir / "o.volcast", o);
    store::StoreReader reader(dir / "o.volcast");
    const TransferFunction tf = parseTransferFunction(SKIN_BONE, "skin-bone");
    const Vec3d c = transformPoint(reader.manifest().levels[0].indexToWorld, {19.5, 17.5, 9.5});
    struct Case {
        const char* name;
        Camera camera;
    };
    std::vector<Case> cases;
    cases.push_back({"orbit", orbitCamera(c, 120, 40, 25, 1.0)});
    Camera inside;
    inside.eye = c;
    inside.target = {c[0] + 1, c[1] + 0.3, c[2] + 0.2};
    inside.fovYDeg = 70;
    cases.push_back({"inside", inside});
    Camera ortho = orbitCamera(c, 120, 0, 0, 1.0);
    ortho.orthographicWidth = 90;
    cases.push_back({"orthographic", ortho});
    Camera axis;  // exactly along the volume's slice axis, through the centre
    const Vec3d slice = transformVector(reader.manifest().levels[0].indexToWorld, {0, 0, 1});
    axis.eye = {c[0] - 300 * slice[0], c[1] - 300 * slice[1], c[2] - 300 * slice[2]};
    axis.target = c;
    axis.up = {1, 0, 0};
    cases.push_back({"along slice axis", axis});
    // 137 m away with a 0.05 degree field of view (the volume still fills the view).
    cases.push_back({"far away", orbitCamera(c, 120, 10, 5, 1.0, 0.05)});
    cases.push_back({"jittered", orbitCamera(c, 120, -50, 30, 1.2)});
    for (const Case& cs : cases) {
        RenderSettings s;
        s.lod = 0;  // full resolution
        s.width = s.height = 48;
        s.camera = cs.camera;
        s.jitter = std::string(cs.name) == "jittered";
        const Image gpu = vk::renderVulkan(context(), reader, tf, s);
        checkFinite(gpu, cs.name);
        const ImageDifference d = compareImages(gpu, renderReference(reader, tf, s));
        std::printf("%-18s rmse %.3g max %.3g\n", cs.name, d.rmse, d.maxAbs);
        EXPECT_LT(d.rmse, 1e-4) << cs.name;
        EXPECT_LT(d.maxAbs, 1e-2) << cs.name;
        double alpha = 0;
        for (size_t i = 3; i < gpu.rgba.size(); i += 4) alpha += gpu.rgba[i];
        EXPECT_GT(alpha, 0.0) << cs.name << ": nothing visible";
    }
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Vulkan, RealChestCtBoneCoverage) {
    VOLCAST_REQUIRE_DATA("raw_ct_chest_lidc2_vtkjs");
    test::TempDir dir;
    RawOptions ro;
    ro.dims = std::array<int64_t, 3>{256, 256, 133};
    ro.dtype = DType::UInt8;
    ro.spacingMm = std::array<double, 3>{1.40625, 1.40625, 2.5};
    auto src = openRawFamily(
        (test::dataDir() / "raw_ct_chest_lidc2_vtkjs/LIDC2.vti/data/b1ad142a1ebc80f957fcdc329e876d51.gz")
            .string(),
        ro);
    convertToStore(*src, dir / "lidc.volcast", ConvertOptions{});
    store::StoreReader reader(dir / "lidc.volcast");
    const TransferFunction bone = parseTransferFunction(
        R"({"type": "data", "data": {"points": [{"x": 150, "rgba": [1, 1, 1, 0]}, {"x": 200, "rgba": [1, 0.95, 0.85, 1]}]}})",
        "bone (8-bit CT)");
    RenderSettings s;
    s.lod = 0;  // full resolution
    s.width = s.height = 128;
    const auto& m = reader.manifest();
    const Vec3d centre = transformPoint(m.levels[0].indexToWorld,
                                        {(m.dims[0] - 1) / 2.0, (m.dims[1] - 1) / 2.0, (m.dims[2] - 1) / 2.0});
    s.camera = orbitCamera(centre, 560, 0, 0, 1.0);
    RenderStats stats;
    const Image img = vk::renderVulkan(context(), reader, bone, s, &stats);
    checkFinite(img, "chest CT");
    int opaque = 0;
    for (size_t i = 3; i < img.rgba.size(); i += 4) opaque += img.rgba[i] > 0.5f;
    const double coverage = double(opaque) / (128.0 * 128.0);
    std::printf("chest CT bone coverage %.4f, bricks resident %lld of %lld\n", coverage,
                (long long)stats.bricksResident, (long long)stats.bricks);
    // Measured 0.0805 on lavapipe; a GPU may differ by float round-off at edges.
    EXPECT_NEAR(coverage, /*measured=*/0.0805, /*tolerance=*/0.005);
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Vulkan, AutoFilterTakesTheTextureUnitOnlyWhereItFiltersInFloat) {
    // Auto: lavapipe's texture unit for r32f and r16 (float weights there: the shader filter's
    // image to coordinate round-off), the exact shader filter for r16f and r8 (lavapipe
    // quantises those) and on every GPU. Bounds: measured on lavapipe (comments) times ~1.5,
    // far below the 8-bit output step (2e-3) and the formats' own errors.
    test::TempDir dir;
    store::StoreReader reader(sheppLoganStore(dir.path(), 16, false));
    const TransferFunction tf = parseTransferFunction(SKIN_BONE, "skin-bone");
    for (AtlasFormat f : {AtlasFormat::Float32, AtlasFormat::Unorm16, AtlasFormat::Float16,
                          AtlasFormat::Unorm8}) {
        RenderSettings s = settings(reader.manifest(), GradientMode::DynamicCd6);
        s.atlasFormat = f;
        const Image exact = vk::renderVulkan(context(), reader, tf, s);
        s.filter = TextureFilter::Auto;
        RenderStats st;
        const Image automatic = vk::renderVulkan(context(), reader, tf, s, &st);
        const bool texture = context().lavapipe() && (f == AtlasFormat::Float32 || f == AtlasFormat::Unorm16);
        EXPECT_EQ(st.filter, texture ? "hardware" : "shader") << toString(f);
        const ImageDifference d = compareImages(automatic, exact);
        std::printf("atlas %-5s auto = %s: rmse %.3g max %.3g against the shader filter\n", toString(f),
                    st.filter.c_str(), d.rmse, d.maxAbs);
        if (texture) {
            EXPECT_LT(d.rmse, 1e-6) << toString(f);    // 5.4e-7 (r32f and r16)
            EXPECT_LT(d.maxAbs, 7e-5) << toString(f);  // 4.6e-5
        } else {
            EXPECT_EQ(d.maxAbs, 0.0) << toString(f);
        }
    }
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Vulkan, SixteenBitAtlasHoldsAnIntegerScanExactly) {
    // The int16 phantom in r16 takes a whole number of codes per HU (k = 65535 / 2000, rounded
    // down, 32), so every level-0 value is its own code: the image is r32f's to the float
    // round-off of decoding lo + code / k (measured: rmse 2.8e-8, max 7.8e-7; bound 1.5 times).
    test::TempDir dir;
    store::StoreReader reader(sheppLoganStore(dir.path(), 16, false));
    const TransferFunction tf = parseTransferFunction(SKIN_BONE, "skin-bone");
    RenderSettings s = settings(reader.manifest(), GradientMode::DynamicCd6);
    s.lod = 0;
    const Image exact = vk::renderVulkan(context(), reader, tf, s);
    s.atlasFormat = AtlasFormat::Unorm16;
    RenderStats st;
    const Image narrow = vk::renderVulkan(context(), reader, tf, s, &st);
    const ImageDifference d = compareImages(narrow, exact);
    std::printf("r16 against r32f: rmse %.3g max %.3g\n", d.rmse, d.maxAbs);
    EXPECT_LT(d.maxAbs, 1.2e-6);
    EXPECT_EQ(st.atlasBytes, st.atlasSlots * 2 * 20 * 20 * 20);  // 16^3 and a 2-voxel apron
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Vulkan, NarrowAtlasFormatsStayWithinTheirQuantisation) {
    // Density stored as (v - lo) / (hi - lo) in 8 bits or as half floats: the image error
    // against the float reference follows the quantisation step (r16f: about 1/2048 relative,
    // 1 HU near the top; r8: 7.8 HU steps); r16 holds this integer phantom exactly (above).
    // Bounds: the measured values (in comments) times about 1.5; r32f keeps TestVulkan's GPU
    // bounds.
    test::TempDir dir;
    store::StoreReader reader(sheppLoganStore(dir.path(), 16, false));
    const TransferFunction tf = parseTransferFunction(SKIN_BONE, "skin-bone");
    RenderSettings s = settings(reader.manifest(), GradientMode::DynamicCd6);
    const Image ref = renderReference(reader, tf, s);
    struct Case {
        AtlasFormat format;
        double rmse, maxAbs;
    };
    for (const Case& c : {Case{AtlasFormat::Float32, 1e-4, 1e-2},       // 3.6e-7 1.6e-5
                          Case{AtlasFormat::Unorm16, 2e-6, 7e-5},       // 3.1e-7 1.6e-5
                          Case{AtlasFormat::Float16, 2.5e-4, 0.017},    // 1.6e-4 0.011
                          Case{AtlasFormat::Unorm8, 5.5e-4, 0.022}}) {  // 3.6e-4 0.0145
        s.atlasFormat = c.format;
        RenderStats st;
        const Image img = vk::renderVulkan(context(), reader, tf, s, &st);
        const ImageDifference d = compareImages(img, ref);
        std::printf("atlas %-5s rmse %.3g max %.3g, atlas %lld bytes\n", toString(c.format), d.rmse,
                    d.maxAbs, (long long)st.atlasBytes);
        EXPECT_NO_THROW(checkFinite(img, toString(c.format)));
        EXPECT_LT(d.rmse, c.rmse) << toString(c.format);
        EXPECT_LT(d.maxAbs, c.maxAbs) << toString(c.format);
    }
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}
