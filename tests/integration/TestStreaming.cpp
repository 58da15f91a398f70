// Out-of-core streaming on lavapipe: images independent of the atlas budget, only
// the bricks a view needs loaded, level of detail, faults named. Small sizes: CI runs these.
#include "TestSupport.h"
#include "VulkanSupport.h"

#include "converters/Convert.h"
#include "core/Error.h"
#include "reference/ReferenceRenderer.h"
#include "render/Geometry.h"
#include "synth/Phantom.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"

#include <algorithm>
#include <cmath>
#include <fstream>

using namespace volcast;

namespace {

vk::Context& context() { return test::vulkanContext(); }

std::filesystem::path phantomStore(const std::filesystem::path& dir, int brickSize = 8) {
    auto src = synth::makeSheppLogan(64);
    ConvertOptions o;
    o.background = -1000.0;
    o.brickSize = brickSize;
    o.chunkBricks = {2, 2, 2};
    o.storeGradient = true;
    const auto path = dir / ("phantom" + std::to_string(brickSize) + ".volcast");
    convertToStore(*src, path, o);
    return path;
}

RenderSettings view(GradientMode g, int size = 64) {
    RenderSettings s;
    s.lod = 0;  // full resolution
    s.width = s.height = size;
    s.camera = orbitCamera({0, 0, 0}, 346, 30, 20, 1.0);
    s.gradient = g;
    // The exact filter: streaming puts bricks in other slots, and lavapipe's texture unit (what
    // Auto takes there) rounds coordinates differently per slot, so only the shader filter
    // gives bit-identical images, which these tests assert.
    s.filter = TextureFilter::Shader;
    return s;
}

struct Scene {
    const char* name;
    const char* tf;
    GradientMode gradient;
};

// The three kinds of scene the issue names: a data TF, a 2D TF with (precomputed) gradients,
// and a curvature TF with an estimator on the fly (whose stencil needs the widest apron).
const Scene SCENES[] = {
    {"data", R"({"type": "data", "data": {"points": [{"x": 0, "rgba": [0.8, 0.6, 0.5, 0]},
        {"x": 300, "rgba": [0.9, 0.8, 0.7, 0.05]}, {"x": 1000, "rgba": [1, 1, 0.9, 0.9]}]},
        "shading": {"model": "none"}})",
     GradientMode::DynamicCd6},
    {"2d-weighted", R"({"type": "2d-weighted",
        "data": {"points": [{"x": 0, "rgba": [0.8, 0.6, 0.5, 0]}, {"x": 1000, "rgba": [1, 1, 0.9, 0.6]}]},
        "gradient": {"points": [{"x": 20, "rgba": [1, 0.8, 0.7, 0]}, {"x": 400, "rgba": [1, 0.8, 0.7, 0.5]}]},
        "weights": {"data": 0.5, "gradient": 1.0},
        "shading": {"model": "phong", "ambient": 0.3, "diffuse": 0.6, "specular": 0.2, "shininess": 16}})",
     GradientMode::PrecomputedCd6},
    {"curvature", R"({"type": "curvature",
        "data": {"points": [{"x": 0, "rgba": [0.8, 0.6, 0.5, 0]}, {"x": 1000, "rgba": [1, 1, 0.9, 0.6]}]},
        "gradient": {"points": [{"x": 20, "rgba": [1, 0.8, 0.7, 0]}, {"x": 400, "rgba": [1, 0.8, 0.7, 0.5]}]},
        "weights": {"data": 1.0, "gradient": 0.5, "curvature": 1.0},
        "curvature": {"distance": 1},
        "shading": {"model": "phong", "ambient": 0.3, "diffuse": 0.6, "specular": 0.2, "shininess": 16}})",
     GradientMode::DynamicCd6},
};

/// Bricks load only as rays ask for them: the ray-guided streaming these tests measure (by
/// default a view whose bricks fit the atlas has them loaded before its first pass).
vk::StreamingOptions rayGuided() {
    vk::StreamingOptions o;
    o.prefetchView = false;
    return o;
}

int64_t slotBytes(const RenderStats& s) {
    return s.atlasBytes / s.atlasSlots;
}

// Faint everywhere, so that rays cross the whole phantom (and need its inner chunks).
const char* FAINT = R"({"type": "data", "data": {"points": [{"x": -900, "rgba": [1, 1, 1, 0]},
    {"x": 1000, "rgba": [1, 1, 1, 0.01]}]}, "shading": {"model": "none"}})";

}  // namespace

TEST(Streaming, StatsReportEveryDeviceAllocationBesideTheBudget) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    const TransferFunction tf = parseTransferFunction(SCENES[0].tf, SCENES[0].name);
    RenderSettings s = view(SCENES[0].gradient, 48);
    s.height = 40;
    RenderStats st;
    vk::renderVulkan(context(), reader, tf, s, &st);
    const RendererMemory& m = st.memory;
    const int64_t pixels = 48 * 40;
    EXPECT_GE(m.atlas, st.atlasBytes);      // the slots the budget counts, and the atlas' padding
    EXPECT_GE(m.rayStates, pixels * 32);    // RayState: acc and next, 32 bytes
    EXPECT_GE(m.output, pixels * 16);       // rgba32f
    EXPECT_GE(m.pageTable, st.bricks * 4);  // every level's pages, level 0's among them
    EXPECT_GE(m.skipMap, 8 * 8 * 8);        // 64^3 voxels in cells of 8^3, one byte each
    EXPECT_GE(m.tables, 4096 * 3 * 16);     // the 1D LUT image
    EXPECT_GE(m.hostVisible, pixels * (32 + 16));  // the rays and the read-back
    EXPECT_EQ(m.deviceLocal(),
              m.atlas + m.skipMap + m.pageTable + m.rayStates + m.output + m.tables);
}

TEST(Streaming, AViewThatFitsTheAtlasLoadsAtOnceAndRendersInOnePass) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    for (const Scene& scene : SCENES) {
        SCOPED_TRACE(scene.name);
        const TransferFunction tf = parseTransferFunction(scene.tf, scene.name);
        const RenderSettings s = view(scene.gradient);
        RenderStats guided, fetched;
        const Image a = vk::renderVulkan(context(), reader, tf, s, &guided, rayGuided());
        const Image b = vk::renderVulkan(context(), reader, tf, s, &fetched);
        EXPECT_EQ(compareImages(a, b).maxAbs, 0.0);
        // The whole phantom is in view: every brick visible under the TF comes before the
        // first pass, so no ray waits.
        ASSERT_EQ(fetched.bricksInFrustum, fetched.bricks);
        EXPECT_EQ(fetched.bricksPrefetched, fetched.bricksVisible);
        EXPECT_EQ(fetched.bricksRequested, 0);
        EXPECT_EQ(fetched.passes, 1);
        EXPECT_GT(guided.passes, 2);
        // An atlas smaller than the view: nothing ahead, the rays ask; the same image.
        vk::StreamingOptions small;
        small.gpuBudget = (fetched.bricksVisible / 2) * slotBytes(fetched);
        RenderStats st;
        EXPECT_EQ(compareImages(a, vk::renderVulkan(context(), reader, tf, s, &st, small)).maxAbs,
                  0.0);
        EXPECT_EQ(st.bricksPrefetched, 0);
        EXPECT_GT(st.passes, 2);
    }
}

TEST(Streaming, ImageDoesNotDependOnTheAtlasBudget) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    for (const Scene& scene : SCENES) {
        SCOPED_TRACE(scene.name);
        const TransferFunction tf = parseTransferFunction(scene.tf, scene.name);
        const RenderSettings s = view(scene.gradient);
        RenderStats all;
        const Image full = vk::renderVulkan(context(), reader, tf, s, &all, rayGuided());
        // Everything fitted: every requested brick uploaded once, nothing evicted. Rays stop
        // at each missing brick, so a cold frame takes as many passes as a ray crosses
        // non-transparent bricks (plus one that finds nothing missing).
        EXPECT_GT(all.passes, 2);
        EXPECT_EQ(all.bricksEvicted, 0);
        EXPECT_EQ(all.bricksUploaded, all.bricksRequested);
        ASSERT_GT(all.bricksRequested, 20);
        // Correct, not merely consistent: the oracle's bounds of TestVulkan.
        const ImageDifference ref = compareImages(full, renderReference(reader, tf, s));
        EXPECT_LT(ref.rmse, 1e-4);
        EXPECT_LT(ref.maxAbs, 1e-2);

        for (int64_t slots : {all.bricksRequested / 2, int64_t(3)}) {
            SCOPED_TRACE(slots);
            vk::StreamingOptions budget;
            budget.gpuBudget = slots * slotBytes(all);
            RenderStats st;
            const Image img = vk::renderVulkan(context(), reader, tf, s, &st, budget);
            EXPECT_EQ(st.atlasSlots, slots);
            EXPECT_GE(st.passes, all.passes);
            if (slots == 3) {
                EXPECT_GT(st.passes, 2 * all.passes);
            }
            EXPECT_GT(st.bricksEvicted, 0);
            EXPECT_GE(st.bricksUploaded, all.bricksRequested);
            EXPECT_EQ(st.bricksRequested, all.bricksRequested);
            // The same samples composited in the same order: identical, not merely close.
            const ImageDifference d = compareImages(img, full);
            EXPECT_EQ(d.maxAbs, 0.0) << "at " << d.worstX << "," << d.worstY;
        }
    }
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Streaming, ASingleSlotStillGivesTheExactImage) {
    test::TempDir dir;
    // 16^3 bricks: 64 of them, so that one slot takes hundreds of passes, not thousands.
    store::StoreReader reader(phantomStore(dir.path(), 16));
    const Scene& scene = SCENES[2];  // curvature: the widest stencil
    const TransferFunction tf = parseTransferFunction(scene.tf, scene.name);
    const RenderSettings s = view(scene.gradient, 32);
    RenderStats all, one;
    const Image full = vk::renderVulkan(context(), reader, tf, s, &all);
    vk::StreamingOptions budget;
    budget.gpuBudget = slotBytes(all);
    budget.hostBudget = 1;  // and a host cache of one brick: every slot is read again
    const Image img = vk::renderVulkan(context(), reader, tf, s, &one, budget);
    EXPECT_EQ(one.atlasSlots, 1);
    // One brick per pass (plus the final pass, which finds nothing missing).
    EXPECT_EQ(one.passes, one.bricksUploaded + 1);
    EXPECT_GT(one.bricksUploaded, all.bricksRequested);
    EXPECT_EQ(compareImages(img, full).maxAbs, 0.0);
    std::printf("one slot: %d passes, %lld uploads, %lld bricks decoded\n", one.passes,
                (long long)one.bricksUploaded, (long long)one.bricksLoaded);
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Streaming, RaysLongerThanALoopOfTheDriverFinish) {
    // 131073 samples a ray, more than the 65535 iterations llvmpipe lets a loop run: the
    // second frame finds every brick resident, so nothing splits the rays into passes.
    test::TempDir dir;
    VolumeInfo info;
    info.dims = {8, 8, 2048};
    info.spacingMm = {1, 1, 1};
    info.dtype = DType::Float32;
    info.source = "column";
    auto src = synth::makeFunctionSource(info, [](int64_t, int64_t, int64_t) { return 100.0; });
    ConvertOptions o;
    o.background.reset();
    convertToStore(*src, dir / "column.volcast", o);
    store::StoreReader reader(dir / "column.volcast");
    const TransferFunction tf = parseTransferFunction(
        R"({"type": "data", "data": {"points": [{"x": 0, "rgba": [1, 1, 1, 0]}, {"x": 200, "rgba": [1, 1, 1, 0.0002]}]},
            "shading": {"model": "none"}})",
        "faint");
    RenderSettings s;
    s.width = s.height = 4;
    s.stepVoxels = 1.0 / 64;
    s.filter = TextureFilter::Shader;
    s.lod = 0;
    s.camera.eye = {3.5, 3.5, -50};
    s.camera.target = {3.5, 3.5, 3000};
    s.camera.up = {0, 1, 0};
    s.camera.orthographicWidth = 4;
    vk::VolumeRenderer renderer(context(), reader, tf, s);
    RenderStats first, second;
    renderer.render(s.camera, &first);
    const Image img = renderer.render(s.camera, &second);
    EXPECT_EQ(second.bricksUploaded, 0);
    EXPECT_EQ(second.samples, 16 * 131073);
    const ImageDifference d = compareImages(img, renderReference(reader, tf, s));
    EXPECT_LT(d.maxAbs, 5e-5) << "pixel " << d.worstX << "," << d.worstY;
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Streaming, CappedUploadsPerPassGiveTheSameImage) {
    // The viewer's cap: at most 3 bricks per pass, the rest decoded during the next pass.
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path(), 16));
    const Scene& scene = SCENES[1];
    const TransferFunction tf = parseTransferFunction(scene.tf, scene.name);
    const RenderSettings s = view(scene.gradient, 32);
    RenderStats all, capped;
    const Image full = vk::renderVulkan(context(), reader, tf, s, &all);
    vk::StreamingOptions o;
    o.maxUploadsPerPass = 3;
    const Image img = vk::renderVulkan(context(), reader, tf, s, &capped, o);
    EXPECT_EQ(compareImages(img, full).maxAbs, 0.0);
    EXPECT_EQ(capped.bricksUploaded, all.bricksUploaded);  // nothing loaded twice
    EXPECT_GE(capped.passes, int((all.bricksUploaded + 2) / 3));
    EXPECT_GT(capped.passes, all.passes);
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Streaming, TransparentCellsInsideBricksAreSkippedWithoutChangingTheImage) {
    // The phantom: within resident bricks many 8^3 cells hold only air (or, under a bone TF,
    // soft tissue). Skipping them takes fewer samples and gives the same image.
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path(), 32));
    for (const Scene& scene : SCENES) {
        const TransferFunction tf = parseTransferFunction(scene.tf, scene.name);
        RenderSettings s = view(scene.gradient, 64);
        RenderStats on, off;
        const Image skipped = vk::renderVulkan(context(), reader, tf, s, &on);
        s.cellSkipping = false;
        const Image full = vk::renderVulkan(context(), reader, tf, s, &off);
        std::printf("%s: %lld samples with cell skipping, %lld without\n", scene.name,
                    (long long)on.samples, (long long)off.samples);
        EXPECT_EQ(compareImages(skipped, full).maxAbs, 0.0) << scene.name;
        // Air cells go under the data TF; with precomputed gradients cells know their
        // gradient-magnitude range, so the 2D TF skips them too. The curvature scene
        // estimates gradients on the fly: only bricks, not cells, can prove transparency.
        if (scene.gradient == GradientMode::DynamicCd6 && std::string(scene.name) != "data")
            EXPECT_LE(on.samples, off.samples) << scene.name;
        else
            EXPECT_LT(double(on.samples), 0.8 * double(off.samples)) << scene.name;
    }
    // Bone only: the soft tissue inside the skull's bricks is skipped too.
    const TransferFunction bone = parseTransferFunction(
        R"({"type": "data", "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]}, {"x": 1000, "rgba": [1, 1, 0.9, 0.9]}]}})",
        "bone");
    RenderSettings s = view(GradientMode::DynamicCd6, 64);
    RenderStats on, off;
    const Image skipped = vk::renderVulkan(context(), reader, bone, s, &on);
    s.cellSkipping = false;
    const Image full = vk::renderVulkan(context(), reader, bone, s, &off);
    std::printf("bone: %lld samples with cell skipping, %lld without\n", (long long)on.samples,
                (long long)off.samples);
    EXPECT_EQ(compareImages(skipped, full).maxAbs, 0.0);
    EXPECT_LT(double(on.samples), 0.8 * double(off.samples));
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Streaming, BudgetSmallerThanOneSlotIsAClearError) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    const TransferFunction tf = parseTransferFunction(SCENES[0].tf, "data");
    vk::StreamingOptions budget;
    budget.gpuBudget = 1000;
    try {
        vk::renderVulkan(context(), reader, tf, view(GradientMode::DynamicCd6), nullptr, budget);
        FAIL() << "expected an error";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Usage);
        EXPECT_NE(std::string(e.what()).find("less than one atlas slot"), std::string::npos) << e.what();
    }
}

namespace {

/// A bone ball (1000 HU, radius 6) in soft tissue (20 HU) filling a cube of @p n voxels:
/// every brick holds data, but under a bone TF only those near the ball can show.
std::filesystem::path ballStore(const std::filesystem::path& dir, int64_t n, const std::string& name) {
    const double c = 20.5;  // the ball sits at the same place in every store
    auto src = synth::makeFunctionSource({n, n, n}, {1, 1, 1}, DType::Int16,
                                         [c](int64_t i, int64_t j, int64_t k) {
                                             const double r = std::hypot(i - c, j - c, k - c);
                                             // Tissue varies so that bricks do not compress away.
                                             return r < 6 ? 1000.0 : 20.0 + double((i * 7 + j * 13 + k * 5) % 11);
                                         },
                                         name);
    ConvertOptions o;
    o.background = -1000.0;
    o.brickSize = 8;
    o.chunkBricks = {2, 2, 2};
    const auto path = dir / (name + ".volcast");
    convertToStore(*src, path, o);
    return path;
}

const char* BONE = R"({"type": "data", "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]},
    {"x": 1000, "rgba": [1, 1, 0.9, 1]}]}, "shading": {"model": "none"}})";

int64_t folderBytes(const std::filesystem::path& p) {
    int64_t n = 0;
    for (const auto& e : std::filesystem::recursive_directory_iterator(p))
        if (e.is_regular_file()) n += int64_t(e.file_size());
    return n;
}

}  // namespace

TEST(Streaming, LoadsOnlyBricksWhoseRangeReachesTheTf) {
    test::TempDir dir;
    store::StoreReader reader(ballStore(dir.path(), 48, "ball48"));
    const TransferFunction bone = parseTransferFunction(BONE, "bone");
    RenderSettings s;
    s.lod = 0;  // full resolution
    s.width = s.height = 64;
    s.camera = orbitCamera({23.5, 23.5, 23.5}, 83, 20, 10, 1.0);
    RenderStats st;
    const Image img = vk::renderVulkan(context(), reader, bone, s, &st);
    // From the store: bricks whose samples can reach bone, i.e. whose own range or a
    // neighbour's (the one-voxel rim they interpolate into) goes above the TF's 300 HU.
    const auto& L = reader.manifest().levels[0].layout;
    int64_t reach = 0;
    for (int64_t z = 0; z < L.bricks[2]; ++z)
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x) {
                float hi = -1e30f;
                for (int64_t dz = -1; dz <= 1; ++dz)
                    for (int64_t dy = -1; dy <= 1; ++dy)
                        for (int64_t dx = -1; dx <= 1; ++dx) {
                            const store::Index3 b{x + dx, y + dy, z + dz};
                            if (b[0] < 0 || b[1] < 0 || b[2] < 0 || b[0] >= L.bricks[0] ||
                                b[1] >= L.bricks[1] || b[2] >= L.bricks[2])
                                continue;
                            hi = std::max(hi, reader.brickSummary(0, b).densityMax);
                        }
                reach += hi > 300 ? 1 : 0;
            }
    EXPECT_EQ(st.bricks, 216);
    EXPECT_EQ(st.bricksVisible, reach);
    EXPECT_LE(st.bricksUploaded, reach);
    EXPECT_LE(st.bricksRequested, reach);
    EXPECT_GT(st.bricksUploaded, 0);
    EXPECT_LT(reach, st.bricks / 2);
    const ImageDifference d = compareImages(img, renderReference(reader, bone, s));
    EXPECT_LT(d.maxAbs, 1e-4);
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Streaming, ZoomedInLoadsOnlyFrustumBricks) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    const TransferFunction tf = parseTransferFunction(SCENES[0].tf, "data");
    RenderSettings s = view(GradientMode::DynamicCd6);
    RenderStats whole, zoomed;
    vk::renderVulkan(context(), reader, tf, s, &whole, rayGuided());
    s.camera = orbitCamera({0, 0, 0}, 346, 30, 20, 5.0);  // close up on the centre
    const Image img = vk::renderVulkan(context(), reader, tf, s, &zoomed, rayGuided());
    EXPECT_EQ(whole.bricksInFrustum, whole.bricks);
    EXPECT_LT(zoomed.bricksInFrustum, zoomed.bricks / 2);
    EXPECT_LE(zoomed.bricksUploaded, zoomed.bricksInFrustum);
    EXPECT_LT(zoomed.bricksUploaded, whole.bricksUploaded);
    EXPECT_LT(compareImages(img, renderReference(reader, tf, s)).maxAbs, 1e-2);
}

TEST(Streaming, BricksBehindAnOpaqueSlabAreNotLoaded) {
    test::TempDir dir;
    // An opaque slab at y in [4, 12) (bricks by = 0, 1) in front of a ball at y ~ 40.
    auto src = synth::makeFunctionSource({64, 64, 64}, {1, 1, 1}, DType::Int16,
                                         [](int64_t i, int64_t j, int64_t k) {
                                             if (j >= 4 && j < 12) return 1000.0;
                                             return std::hypot(i - 32.0, j - 40.0, k - 32.0) < 12 ? 1000.0 : -1000.0;
                                         },
                                         "slab");
    ConvertOptions o;
    o.background = -1000.0;
    o.brickSize = 8;
    convertToStore(*src, dir / "slab.volcast", o);
    store::StoreReader reader(dir / "slab.volcast");
    const TransferFunction bone = parseTransferFunction(BONE, "bone");
    RenderSettings s;
    s.lod = 0;  // full resolution
    s.width = s.height = 64;
    // Orthographic, looking along +y: every ray enters through the front and meets the slab.
    s.camera.eye = {31.5, -100, 31.5};
    s.camera.target = {31.5, 0, 31.5};
    s.camera.up = {0, 0, 1};
    s.camera.orthographicWidth = 64;
    RenderStats st;
    const Image img = vk::renderVulkan(context(), reader, bone, s, &st, rayGuided());
    // Visible under the TF: the slab's bricks (y 0..1, neighbours to y 2) and the ball's.
    EXPECT_GT(st.bricksVisible, 8 * 8 * 3);
    // Loaded: only the slab's two brick layers (the rays terminate inside them).
    EXPECT_LE(st.bricksUploaded, 8 * 8 * 2);
    EXPECT_LE(st.bricksLoaded, 8 * 8 * 3);  // with the aprons' neighbours
    EXPECT_LT(compareImages(img, renderReference(reader, bone, s)).maxAbs, 1e-4);
}

TEST(Streaming, FarCameraUsesACoarseLevel) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    const TransferFunction tf = parseTransferFunction(SCENES[0].tf, "data");
    RenderSettings s = view(GradientMode::DynamicCd6, 64);
    s.camera = orbitCamera({0, 0, 0}, 346, 30, 20, 0.25);  // four times farther away
    s.lod = LOD_AUTO;
    RenderStats st, fine;
    const Image coarse = vk::renderVulkan(context(), reader, tf, s, &st);
    EXPECT_GE(st.level, 1);
    // The oracle renders the same level (it applies the same rule).
    RenderStats rs;
    const Image ref = renderReference(reader, tf, s, &rs);
    EXPECT_EQ(rs.level, st.level);
    EXPECT_LT(compareImages(coarse, ref).rmse, 1e-4);
    // --lod 0 forces full resolution; what the coarse level costs in image error is bounded.
    s.lod = 0;
    const Image full = vk::renderVulkan(context(), reader, tf, s, &fine);
    EXPECT_EQ(fine.level, 0);
    const ImageDifference d = compareImages(coarse, full);
    std::printf("lod %d against lod 0: rmse %.4g, max %.4g\n", st.level, d.rmse, d.maxAbs);
    // Measured: level 2, rmse 0.058. The phantom's 1000 HU skull is two to three voxels thick:
    // averaged 4x4x4 with air and brain, much of it falls below the TF's ramp (filtering
    // before classification), the classic cost of a coarse level on thin bright structures.
    EXPECT_EQ(st.level, 2);
    EXPECT_LT(d.rmse, 0.075);
    EXPECT_LT(st.bricksUploaded, fine.bricksUploaded);
    // Close up, auto is level 0.
    s.lod = LOD_AUTO;
    s.camera = orbitCamera({0, 0, 0}, 346, 30, 20, 1.0);
    s.width = s.height = 256;
    RenderStats near;
    vk::renderVulkan(context(), reader, tf, s, &near);
    EXPECT_EQ(near.level, 0);
}

TEST(Streaming, BytesReadFollowTheWorkingSetNotTheStoreSize) {
    test::TempDir dir;
    const auto small = ballStore(dir.path(), 48, "ball48");
    const auto large = ballStore(dir.path(), 160, "ball160");
    const TransferFunction bone = parseTransferFunction(BONE, "bone");
    RenderSettings s;
    s.lod = 0;  // full resolution
    s.width = s.height = 64;
    // The same view of the ball (at the same place in both stores).
    s.camera = orbitCamera({20.5, 20.5, 20.5}, 40, 20, 10, 1.0);
    RenderStats a, b;
    {
        store::StoreReader r(small);
        vk::renderVulkan(context(), r, bone, s, &a);
    }
    {
        store::StoreReader r(large);
        vk::renderVulkan(context(), r, bone, s, &b);
    }
    const int64_t smallBytes = folderBytes(small), largeBytes = folderBytes(large);
    std::printf("store %lld vs %lld bytes; read %lld vs %lld bytes\n", (long long)smallBytes,
                (long long)largeBytes, (long long)a.bytesRead, (long long)b.bytesRead);
    ASSERT_GT(largeBytes, 10 * smallBytes);
    EXPECT_EQ(a.bricksUploaded, b.bricksUploaded);
    EXPECT_LT(b.bytesRead, 2 * a.bytesRead + 65536);
    EXPECT_LT(b.bytesRead, largeBytes / 10);
}

TEST(Streaming, MissingOrCorruptChunkNamesTheBrick) {
    test::TempDir dir;
    const auto path = phantomStore(dir.path());
    const TransferFunction tf = parseTransferFunction(FAINT, "faint");
    // A chunk inside the skull: every ray through the centre needs it.
    const auto chunk = path / "L0" / "c_2_2_2.vdb";
    ASSERT_TRUE(std::filesystem::exists(chunk));
    for (bool corrupt : {false, true}) {
        SCOPED_TRACE(corrupt ? "corrupt" : "missing");
        const auto saved = dir / "saved.vdb";
        std::filesystem::copy_file(chunk, saved, std::filesystem::copy_options::overwrite_existing);
        if (corrupt) {
            std::filesystem::resize_file(chunk, std::filesystem::file_size(chunk) / 2);
        } else {
            std::filesystem::remove(chunk);
        }
        store::StoreReader reader(path);
        try {
            vk::renderVulkan(context(), reader, tf, view(GradientMode::DynamicCd6));
            FAIL() << "expected an error";
        } catch (const Error& e) {
            const std::string what = e.what();
            EXPECT_EQ(e.category(), ErrorCategory::Format) << what;
            EXPECT_NE(what.find("c_2_2_2.vdb"), std::string::npos) << what;
            EXPECT_NE(what.find("brick"), std::string::npos) << what;
        }
        std::filesystem::copy_file(saved, chunk, std::filesystem::copy_options::overwrite_existing);
    }
}

TEST(Streaming, LaterFramesReuseResidentBricks) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    const TransferFunction tf = parseTransferFunction(SCENES[0].tf, "data");
    const RenderSettings s = view(GradientMode::DynamicCd6);
    vk::VolumeRenderer renderer(context(), reader, tf, s);
    RenderStats first, second, turned;
    const Image a = renderer.render(s.camera, &first);
    const Image b = renderer.render(s.camera, &second);
    EXPECT_GT(first.bricksUploaded, 0);
    EXPECT_EQ(second.bricksUploaded, 0);
    EXPECT_EQ(second.bricksLoaded, 0);
    EXPECT_EQ(second.passes, 1);
    EXPECT_EQ(compareImages(a, b).maxAbs, 0.0);
    // Another view of the same scene needs few new bricks.
    renderer.render(orbitCamera({0, 0, 0}, 346, 60, 20, 1.0), &turned);
    EXPECT_LT(turned.bricksUploaded, first.bricksUploaded / 2);
}

TEST(Streaming, ARendererGoesOnCorrectlyAfterAFaultyChunk) {
    test::TempDir dir;
    const auto path = phantomStore(dir.path());
    const TransferFunction tf = parseTransferFunction(FAINT, "faint");
    const RenderSettings s = view(GradientMode::DynamicCd6, 48);
    const auto chunk = path / "L0" / "c_2_2_2.vdb";
    const auto saved = dir / "saved.vdb";
    std::filesystem::copy_file(chunk, saved);
    RenderStats full;
    Image expected;
    {
        store::StoreReader reader(path);
        expected = vk::renderVulkan(context(), reader, tf, s, &full);
    }
    // A small atlas, so that the failing upload has evicted bricks to account for.
    vk::StreamingOptions budget;
    budget.gpuBudget = 6 * (full.atlasBytes / full.atlasSlots);
    store::StoreReader reader(path);
    vk::VolumeRenderer renderer(context(), reader, tf, s, budget);
    std::filesystem::remove(chunk);
    EXPECT_THROW(renderer.render(s.camera), Error);
    std::filesystem::copy_file(saved, chunk);
    // The renderer that saw the fault goes on with a consistent atlas: its next frame is exact.
    EXPECT_EQ(compareImages(renderer.render(s.camera), expected).maxAbs, 0.0);
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Streaming, ChangingTheTfKeepsResidentBricksAndMatchesAFreshRenderer) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    const RenderSettings s = view(GradientMode::DynamicCd6, 48);
    const TransferFunction soft = parseTransferFunction(SCENES[0].tf, "data");
    // Same kind, another ramp: only bone (bricks near the skull) stays visible.
    const TransferFunction bone = parseTransferFunction(
        R"({"type": "data", "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]},
            {"x": 1000, "rgba": [1, 1, 0.9, 0.9]}]}, "shading": {"model": "none"}})", "bone");
    const TransferFunction thresholded = parseTransferFunction(
        R"({"type": "thresholded", "threshold": 300,
            "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]}, {"x": 1000, "rgba": [1, 1, 1, 0.8]}]},
            "gradient": {"points": [{"x": 0, "rgba": [0.9, 0.6, 0.5, 0]}, {"x": 400, "rgba": [0.9, 0.6, 0.5, 0.3]}]}})",
        "thresholded");
    vk::VolumeRenderer renderer(context(), reader, soft, s);
    RenderStats first, changed, fresh;
    renderer.render(s.camera, &first);
    renderer.setTransferFunction(bone);
    const Image img = renderer.render(s.camera, &changed);
    const Image expected = vk::renderVulkan(context(), reader, bone, s, &fresh);
    EXPECT_EQ(compareImages(img, expected).maxAbs, 0.0);
    EXPECT_EQ(changed.bricksVisible, fresh.bricksVisible);
    EXPECT_LT(changed.bricksVisible, first.bricksVisible);
    // Bricks the soft TF loaded stay resident: far fewer uploads than a cold start.
    EXPECT_LT(changed.bricksUploaded, fresh.bricksUploaded / 2);
    // Back to the wider TF: cells the bone TF had shown transparent are visible again (the
    // skip map is rebuilt, not kept).
    renderer.setTransferFunction(soft);
    EXPECT_EQ(compareImages(renderer.render(s.camera), vk::renderVulkan(context(), reader, soft, s)).maxAbs,
              0.0);
    // Another kind compiles another shader: the renderer starts over, and is still exact.
    renderer.setTransferFunction(thresholded);
    EXPECT_EQ(compareImages(renderer.render(s.camera), vk::renderVulkan(context(), reader, thresholded, s)).maxAbs,
              0.0);
    EXPECT_EQ(context().validationErrors(), 0) << context().lastValidationMessage();
}

TEST(Streaming, ProgressiveStepsConvergeToTheExactFrame) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    const TransferFunction tf = parseTransferFunction(SCENES[2].tf, "curvature");
    const RenderSettings s = view(SCENES[2].gradient, 48);
    RenderStats whole;
    const Image expected = vk::renderVulkan(context(), reader, tf, s, &whole, rayGuided());
    vk::VolumeRenderer renderer(context(), reader, tf, s);
    bool done = false;
    int steps = 0;
    Image img, first;
    while (!done) {
        img = renderer.renderStep(s.camera, 1, done);
        if (steps++ == 0) first = img;
        EXPECT_NO_THROW(checkFinite(img, "progressive step"));
        ASSERT_LE(steps, whole.passes);
    }
    EXPECT_EQ(steps, whole.passes);  // one pass per step: the same passes as one whole frame
    EXPECT_EQ(compareImages(img, expected).maxAbs, 0.0);
    EXPECT_GT(compareImages(first, expected).maxAbs, 0.0);  // the first step was a preview
    // Converged: another step with the same camera does nothing and keeps the image.
    RenderStats idle;
    EXPECT_EQ(compareImages(renderer.renderStep(s.camera, 1, done, &idle), expected).maxAbs, 0.0);
    EXPECT_TRUE(done);
    EXPECT_EQ(idle.passes, 0);
    // A new camera starts a new frame.
    renderer.renderStep(orbitCamera({0, 0, 0}, 346, 80, 20, 1.0), 1, done);
    EXPECT_FALSE(done);
}

TEST(Streaming, ThePreviewLevelSurvivesATfThatRebuildsTheRenderer) {
    test::TempDir dir;
    store::StoreReader reader(phantomStore(dir.path()));
    const RenderSettings s = view(GradientMode::DynamicCd6);
    vk::VolumeRenderer renderer(context(), reader, parseTransferFunction(SCENES[0].tf, "data"), s);
    renderer.setPreviewLevels(1);
    RenderStats before, after;
    renderer.render(s.camera, &before);
    EXPECT_EQ(before.level, 1);
    // A curvature TF needs another shader and a wider apron: the renderer is set up again.
    renderer.setTransferFunction(parseTransferFunction(SCENES[2].tf, "curvature"));
    renderer.render(s.camera, &after);
    EXPECT_EQ(after.level, 1);
}

TEST(Streaming, FormatOneStoresReadAndRenderAsFormatTwo) {
    // Format 1 stores the gradient magnitude as grids; format 2 derives it from the stored
    // gradient. Both read the same voxels, and render the same images on the GPU and in the
    // reference.
    test::TempDir dir;
    const auto v1 = dir / "v1.volcast", v2 = dir / "v2.volcast";
    for (int version : {1, 2}) {
        auto src = synth::makeSheppLogan(16);
        ConvertOptions o;
        o.background = -1000.0;
        o.brickSize = 16;
        o.storeGradient = true;
        o.formatVersion = version;
        convertToStore(*src, version == 1 ? v1 : v2, o);
    }
    store::StoreReader a(v1), b(v2);
    ASSERT_EQ(a.manifest().formatVersion, 1);
    ASSERT_TRUE(a.manifest().storesChannel(store::Channel::GradientMagnitude));
    ASSERT_EQ(b.manifest().formatVersion, store::FORMAT_VERSION);
    ASSERT_FALSE(b.manifest().storesChannel(store::Channel::GradientMagnitude));
    ASSERT_EQ(a.manifest().levels.size(), b.manifest().levels.size());
    for (int l = 0; l < int(a.manifest().levels.size()); ++l)
        for (store::Channel c :
             {store::Channel::Density, store::Channel::Gradient, store::Channel::GradientMagnitude})
            EXPECT_EQ(a.readLevel(l, c), b.readLevel(l, c))
                << "level " << l << " " << store::channelName(c);
    for (const Scene& scene : SCENES) {
        SCOPED_TRACE(scene.name);
        const TransferFunction tf = parseTransferFunction(scene.tf, scene.name);
        const RenderSettings s = view(scene.gradient);
        const Image ia = vk::renderVulkan(context(), a, tf, s),
                    ib = vk::renderVulkan(context(), b, tf, s);
        EXPECT_EQ(compareImages(ia, ib).maxAbs, 0.0);
        EXPECT_GT(*std::max_element(ia.rgba.begin(), ia.rgba.end()),
                  0.05f);  // the phantom is in view
        EXPECT_EQ(compareImages(renderReference(a, tf, s), renderReference(b, tf, s)).maxAbs, 0.0);
    }
}
