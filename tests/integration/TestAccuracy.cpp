// The Vulkan path against the CPU reference at the settings a user renders with (the default
// filter, estimator, step, level of detail and early termination), and with each filter, on the
// real scans of ../shared/data, for every transfer-function kind and estimator; and relative
// transfer functions that mean the same on scans of different value ranges.
//
// Bounds. What separates the two backends is float against double: sample positions, texel
// coordinates (the texture unit's, under the default filter on lavapipe), 4096-entry tables
// against exact piecewise-linear functions. The classified inputs are checked first, on a slice
// through each scan (ClassifiedInputsAgreeOnASliceThroughEachScan):
//  - value: a position error of a float's 2^-24 relative to coordinates of at most 2048 texels
//    (lavapipe's largest 3D image) is 1.2e-4 voxel, and a value can change by at most the
//    value range within a voxel: |dv| <= 1.2e-4 of the range;
//  - |g|: the estimators are differences of such values over d voxels, required within 1e-4 of
//    the level's largest magnitude;
//  - curvature: eq. 7 as regularised (TransferFunction.h) moves by at most 2 |dg| / eps per dot
//    product, and eps (the median |g|) is within 1/300 of the largest |g| on these scans, so
//    |dk| <= 2 sqrt(3) 300 * 1e-4 = 0.1 at worst; required within 1e-3, a hundred times below.
// A transfer function multiplies these by its slopes: a sample's opacity moves by at most
// S_v |dv| + S_g |dg| + S_k |dk| (S: the largest opacity change per unit of each input), and a
// pixel by at most the sum of that over the samples a ray composites in the TFs' ramps. With the
// inputs above and the example TFs' slopes (ct-bone: 0.8 per 700 HU, so 1.2e-4 x 3400 HU gives
// 5e-4 per sample), the images must then stay within the suite's GPU-vs-reference bounds,
// rmse < 1e-4 and max < 1e-2 on linear RGBA (as TestVulkan), which the renders below check.
#include "TestSupport.h"
#include "VulkanSupport.h"

#include "converters/Convert.h"
#include "converters/dicom/DicomReader.h"
#include "converters/raw/RawReader.h"
#include "reference/ReferenceRenderer.h"
#include "render/Geometry.h"
#include "render/StoreTransferFunction.h"
#include "stream/Lod.h"
#include "synth/Phantom.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>

using namespace volcast;

namespace {

std::filesystem::path examples() { return std::filesystem::path(VOLCAST_SOURCE_DIR) / "tools" / "tf"; }

/// Transfer functions of every kind in relative domains, so that one set serves every scan:
/// the brightest tenth of the values, the strongest tenth of the gradients.
const std::map<std::string, std::string>& kindTfs() {
    static const std::map<std::string, std::string> tfs = {
        {"data", R"({"type": "data", "data": {"domain": "percentile", "points": [
            {"x": 88, "rgba": [0.9, 0.8, 0.7, 0]}, {"x": 99, "rgba": [1, 0.95, 0.9, 0.4]}]}})"},
        {"gradient", R"({"type": "gradient", "gradient": {"domain": "percentile", "points": [
            {"x": 85, "rgba": [0.9, 0.6, 0.5, 0]}, {"x": 99, "rgba": [0.9, 0.6, 0.5, 0.3]}]}})"},
        {"thresholded", R"({"type": "thresholded", "threshold": 90,
            "data": {"domain": "percentile", "points": [{"x": 90, "rgba": [1, 1, 1, 0]}, {"x": 99.5, "rgba": [1, 0.9, 0.8, 0.6]}]},
            "gradient": {"domain": "percentile", "points": [{"x": 80, "rgba": [0.9, 0.6, 0.5, 0]}, {"x": 98, "rgba": [0.9, 0.6, 0.5, 0.2]}]}})"},
        {"2d-weighted", R"({"type": "2d-weighted", "weights": {"data": 0.5, "gradient": 1},
            "data": {"domain": "percentile", "points": [{"x": 70, "rgba": [0.8, 0.5, 0.5, 0]}, {"x": 95, "rgba": [0.9, 0.6, 0.5, 0.05]}]},
            "gradient": {"domain": "percentile", "points": [{"x": 85, "rgba": [1, 0.85, 0.75, 0]}, {"x": 97, "rgba": [1, 0.85, 0.75, 0.15]}]},
            "shading": {"model": "blinn-phong"}})"},
        {"curvature", R"({"type": "curvature", "weights": {"data": 1, "gradient": 0.5, "curvature": 1},
            "data": {"domain": "percentile", "points": [{"x": 80, "rgba": [0.85, 0.75, 0.7, 0]}, {"x": 95, "rgba": [0.9, 0.8, 0.75, 0.1]}]},
            "gradient": {"domain": "percentile", "points": [{"x": 85, "rgba": [1, 0.9, 0.85, 0]}, {"x": 97, "rgba": [1, 0.9, 0.85, 0.2]}]},
            "curvature": {"map": {"points": [{"x": 1.5, "rgba": [1, 1, 1, 1]}, {"x": 1.72, "rgba": [1, 1, 1, 0]}]}}})"},
    };
    return tfs;
}

/// A Kniss-style table over the store's value and gradient ranges: opaque where both are high.
TransferFunction tableTf(const store::StoreManifest& m) {
    const double v0 = m.valueRange[0], v1 = m.valueRange[1];
    const double g1 = std::max(m.levels[0].gradientMagnitudeRange[1], 1e-6);
    std::vector<double> rgba;
    const int nv = 8, ng = 4;
    for (int j = 0; j < ng; ++j)
        for (int i = 0; i < nv; ++i) {
            const double a = (i >= 5 ? 0.15 : 0.0) * (j >= 1 ? 1.0 : 0.3);
            rgba.insert(rgba.end(), {0.9, 0.8, 0.7, a});
        }
    TransferFunction tf;
    tf.kind = TfKind::Table2D;
    tf.table = TransferFunction2DTable({v0, v1}, {0, g1}, nv, ng, rgba);
    return tf;
}

/// Opposite corners of the level-0 box in world space, and its centre.
struct WorldBox {
    Vec3d lo, hi, centre;
};
WorldBox worldBox(const store::StoreManifest& m) {
    const Affine& w = m.levels[0].indexToWorld;
    WorldBox b;
    b.lo = transformPoint(w, {-0.5, -0.5, -0.5});
    b.hi = transformPoint(w, {m.dims[0] - 0.5, m.dims[1] - 0.5, m.dims[2] - 0.5});
    for (size_t a = 0; a < 3; ++a) b.centre[a] = (b.lo[a] + b.hi[a]) / 2;
    return b;
}

struct Scan {
    std::string name;
    std::filesystem::path store;
    std::vector<std::string> presets;  ///< example TFs of tools/tf/ written for this scan
};

/// Renders @p tf both ways and checks the suite's bounds, at the defaults and each filter.
void agree(const Scan& scan, store::StoreReader& reader, const std::string& tfName,
           const TransferFunction& tf, GradientMode gradient) {
    RenderSettings s;  // the defaults: step, filter, estimator, termination
    s.lod = LOD_AUTO;  // the command line's default level of detail
    s.width = s.height = 48;
    s.gradient = gradient;
    const auto& m = reader.manifest();
    const WorldBox b = worldBox(m);
    s.camera = orbitCamera(b.centre, std::hypot(b.hi[0] - b.lo[0], b.hi[1] - b.lo[1], b.hi[2] - b.lo[2]),
                           35, 20, 1.2);
    const Image ref = renderReference(reader, tf, s);
    double peak = 0;
    for (size_t i = 3; i < ref.rgba.size(); i += 4) peak = std::max(peak, double(ref.rgba[i]));
    std::string autoPicks;
    for (TextureFilter f : {TextureFilter::Auto, TextureFilter::Shader, TextureFilter::Hardware}) {
        if (toString(f) == autoPicks) continue;  // the same render as the default's
        s.filter = f;
        RenderStats st;
        const Image gpu = vk::renderVulkan(test::vulkanContext(), reader, tf, s, &st);
        if (f == TextureFilter::Auto) autoPicks = st.filter;
        const ImageDifference d = compareImages(gpu, ref);
        std::printf("%-7s %-22s %-20s %-8s (%-8s) rmse %.2g max %.2g (alpha peak %.2f, level %d)\n",
                    scan.name.c_str(), tfName.c_str(), toString(gradient), toString(f), st.filter.c_str(),
                    d.rmse, d.maxAbs, peak, st.level);
        const std::string what = scan.name + " " + tfName + " " + toString(gradient) + " " + toString(f);
        EXPECT_LT(d.rmse, 1e-4) << what << " worst at " << d.worstX << "," << d.worstY;
        EXPECT_LT(d.maxAbs, 1e-2) << what << " worst at " << d.worstX << "," << d.worstY;
    }
    EXPECT_GT(peak, 0.05) << scan.name << " " << tfName << ": the view shows nothing to compare";
}

/// The presets and the kinds @p kinds (every kind when empty; {"none"}: presets only) at
/// @p gradient on @p scan.
void agreeAll(const Scan& scan, GradientMode gradient, const std::vector<std::string>& kinds = {}) {
    store::StoreReader reader(scan.store);
    auto wanted = [&](const std::string& k) {
        return kinds.empty() || std::find(kinds.begin(), kinds.end(), k) != kinds.end();
    };
    for (const auto& [name, json] : kindTfs())
        if (wanted(name)) agree(scan, reader, name, parseTransferFunction(json, name), gradient);
    if (wanted("2d-table")) agree(scan, reader, "2d-table", tableTf(reader.manifest()), gradient);
    for (const std::string& p : scan.presets)
        agree(scan, reader, p, loadTransferFunction(examples() / (p + ".json")), gradient);
}

/// Every kind at the default estimator; the others with the kinds that use their gradients
/// most (curvature normalises them, thresholded classifies by their magnitude).
const std::vector<std::string> GRADIENT_KINDS{"curvature", "thresholded"};

/// The real scans as stores, each converted once per test process, when first asked for.
class RealScans : public ::testing::Test {
protected:
    /// "mr-acr" and "mr-head" (cd6, cd27, adaptive gradients by @p e), "chest" (cd6), "ct"
    /// (no gradient channel: its 44 M voxels of gradients would be 0.7 GB in the reference).
    static const std::filesystem::path& store(const std::string& scan, GradientEstimator e = GradientEstimator::Cd6) {
        const std::string key = scan + "-" + toString(e);
        if (auto it = sStores.find(key); it != sStores.end()) return it->second;
        if (!sDir) sDir = std::make_unique<test::TempDir>();
        const auto data = test::dataDir();
        std::unique_ptr<VolumeSource> src;
        if (scan == "mr-acr") {
            src = openDicom({(data / "mr_acr_phantom_siemens/dicom").string()});
        } else if (scan == "mr-head") {
            src = openRawFamily((data / "raw_mr_head_vtk/HeadMRVolume.mhd").string(), RawOptions{});
        } else if (scan == "chest") {
            RawOptions ro;
            ro.dims = std::array<int64_t, 3>{256, 256, 133};
            ro.dtype = DType::UInt8;
            ro.spacingMm = std::array<double, 3>{1.40625, 1.40625, 2.5};
            src = openRawFamily(
                (data / "raw_ct_chest_lidc2_vtkjs/LIDC2.vti/data/b1ad142a1ebc80f957fcdc329e876d51.gz").string(), ro);
        } else {
            src = openDicom({(data / "ct_atcm_phantom_ge/dicom").string()});
        }
        ConvertOptions o;
        o.storeGradient = scan != "ct";
        o.estimator = e;
        const auto path = *sDir / (key + ".volcast");
        convertToStore(*src, path, o);
        return sStores[key] = path;
    }
    static void TearDownTestSuite() {
        sStores.clear();
        sDir.reset();
    }
    static inline std::unique_ptr<test::TempDir> sDir;
    static inline std::map<std::string, std::filesystem::path> sStores;
};

}  // namespace

TEST_F(RealScans, MrPhantomAgreesForEveryKindAndEstimator) {
    VOLCAST_REQUIRE_DATA("mr_acr_phantom_siemens");
    const std::vector<std::string> presets{"mr-brain-curvature"};
    agreeAll({"MR ACR", store("mr-acr"), presets}, GradientMode::DynamicCd6);
    agreeAll({"MR ACR", store("mr-acr"), presets}, GradientMode::Spherical, GRADIENT_KINDS);
    agreeAll({"MR ACR", store("mr-acr"), presets}, GradientMode::PrecomputedCd6, GRADIENT_KINDS);
    agreeAll({"MR ACR", store("mr-acr", GradientEstimator::Cd27), presets}, GradientMode::PrecomputedCd27, GRADIENT_KINDS);
    agreeAll({"MR ACR", store("mr-acr", GradientEstimator::Adaptive), presets}, GradientMode::PrecomputedAdaptive, GRADIENT_KINDS);
    EXPECT_EQ(test::vulkanContext().validationErrors(), 0) << test::vulkanContext().lastValidationMessage();
}

TEST_F(RealScans, MrHeadAgreesForEveryKindAndEstimator) {
    VOLCAST_REQUIRE_DATA("raw_mr_head_vtk");
    const std::vector<std::string> presets{"mr-brain-curvature"};
    agreeAll({"MR head", store("mr-head"), presets}, GradientMode::DynamicCd6);
    agreeAll({"MR head", store("mr-head"), presets}, GradientMode::Spherical, GRADIENT_KINDS);
    agreeAll({"MR head", store("mr-head"), presets}, GradientMode::PrecomputedCd6, GRADIENT_KINDS);
    agreeAll({"MR head", store("mr-head", GradientEstimator::Cd27), presets}, GradientMode::PrecomputedCd27, GRADIENT_KINDS);
    agreeAll({"MR head", store("mr-head", GradientEstimator::Adaptive), presets}, GradientMode::PrecomputedAdaptive, GRADIENT_KINDS);
}

TEST_F(RealScans, ChestCtAgreesForEveryKind) {
    VOLCAST_REQUIRE_DATA("raw_ct_chest_lidc2_vtkjs");
    agreeAll({"chest", store("chest"), {}}, GradientMode::DynamicCd6);
    agreeAll({"chest", store("chest"), {}}, GradientMode::PrecomputedCd6, GRADIENT_KINDS);
}

TEST_F(RealScans, FullSizeCtAgreesWithTheCtPresets) {
    VOLCAST_REQUIRE_DATA("ct_atcm_phantom_ge");
    const Scan ct{"GE CT", store("ct"),
                  {"ct-bone", "ct-gradient", "ct-skin-bone-thresholded", "ct-brain-2d", "mr-brain-curvature"}};
    // The presets only (mr-brain-curvature is the curvature kind): every render reads or
    // uploads the 44 M voxels again.
    agreeAll(ct, GradientMode::DynamicCd6, {"none"});
}

TEST(RelativeTransferFunctions, OnePresetLooksTheSameOn8BitAnd12BitScans) {
    // The 8-bit MR head, and the same voxels times 16 as a 12-bit scan (0..4080): normalized
    // and percentile functions bind to points 16 times as large, gradients included, so the
    // two render the same image (their inputs differ by a power of two, exactly).
    VOLCAST_REQUIRE_DATA("raw_mr_head_vtk");
    test::TempDir dir;
    auto src8 = openRawFamily((test::dataDir() / "raw_mr_head_vtk/HeadMRVolume.mhd").string(), RawOptions{});
    convertToStore(*src8, dir / "mr8.volcast", ConvertOptions{});
    store::StoreReader r8(dir / "mr8.volcast");
    const auto values = r8.readLevel(0, store::Channel::Density);
    VolumeInfo info = src8->info();
    info.dtype = DType::UInt16;
    const auto dims = info.dims;
    auto src12 = synth::makeFunctionSource(info, [&](int64_t i, int64_t j, int64_t k) {
        return 16.0 * values[size_t(i + dims[0] * (j + dims[1] * k))];
    });
    convertToStore(*src12, dir / "mr12.volcast", ConvertOptions{});
    store::StoreReader r12(dir / "mr12.volcast");
    EXPECT_EQ(r12.manifest().valueRange[1], 16 * r8.manifest().valueRange[1]);
    for (const std::string& name : {std::string("mr-brain-curvature"), std::string("percentile thresholded")}) {
        const TransferFunction tf = name == "mr-brain-curvature"
                                        ? loadTransferFunction(examples() / (name + ".json"))
                                        : parseTransferFunction(kindTfs().at("thresholded"), name);
        ASSERT_FALSE(tf.absolute());
        const TransferFunction b8 = bindToStore(tf, r8.manifest()), b12 = bindToStore(tf, r12.manifest());
        for (size_t i = 0; i < b8.data.points().size(); ++i)
            EXPECT_DOUBLE_EQ(b12.data.points()[i].x, 16 * b8.data.points()[i].x) << name;
        for (size_t i = 0; i < b8.gradient.points().size(); ++i)
            EXPECT_DOUBLE_EQ(b12.gradient.points()[i].x, 16 * b8.gradient.points()[i].x) << name;
        RenderSettings s;
        s.lod = 0;  // full resolution
        s.width = s.height = 64;
        s.camera = orbitCamera(transformPoint(r8.manifest().levels[0].indexToWorld, {23.5, 30.5, 20.5}),
                               330, 30, 15, 1.2);
        const Image a = vk::renderVulkan(test::vulkanContext(), r8, tf, s);
        const Image b = vk::renderVulkan(test::vulkanContext(), r12, tf, s);
        double peak = 0;
        for (size_t i = 3; i < a.rgba.size(); i += 4) peak = std::max(peak, double(a.rgba[i]));
        const ImageDifference d = compareImages(a, b);
        std::printf("%-24s 8-bit vs 12-bit: rmse %.2g max %.2g (alpha peak %.2f)\n", name.c_str(), d.rmse,
                    d.maxAbs, peak);
        EXPECT_GT(peak, 0.05) << name;
        // Float round-off only: the texture unit's coordinates and values 16 times as large.
        EXPECT_LT(d.maxAbs, 1e-4) << name;
    }
}

namespace {

/// The classified inputs of the first sample of every ray, read through transfer functions
/// that are linear in them: an orthographic image plane through the middle of the scan starts
/// every ray there, so the first samples form a slice through it, and an opaque first sample
/// ends each ray. value: colour (v - lo) / (hi - lo); gradient: |g| / gmax; curvature:
/// opacity k / sqrt(3) without opacity correction and with termination at any opacity.
struct Probe {
    const char* name;
    std::string tf;
    int channel;     ///< where the input is: 0 red, 3 alpha
    double scale;    ///< the input is channel * scale
};

std::vector<Probe> probes(const store::StoreManifest& m, int level) {
    char v[256], g[256];
    const double gmax = std::max(m.levels[size_t(level)].gradientMagnitudeRange[1], 1e-6);
    std::snprintf(v, sizeof v, R"({"type": "data", "shading": {"model": "none"}, "data": {"points": [
        {"x": %.17g, "rgba": [0, 0, 0, 1]}, {"x": %.17g, "rgba": [1, 1, 1, 1]}]}})", m.valueRange[0], m.valueRange[1]);
    std::snprintf(g, sizeof g, R"({"type": "gradient", "shading": {"model": "none"}, "gradient": {"points": [
        {"x": 0, "rgba": [0, 0, 0, 1]}, {"x": %.17g, "rgba": [1, 1, 1, 1]}]}})", gmax);
    const std::string k = R"({"type": "curvature", "shading": {"model": "none"},
        "weights": {"data": 1, "gradient": 0, "curvature": 0.5773502691896258},
        "data": {"points": [{"x": 0, "rgba": [1, 1, 1, 1]}]}, "gradient": {"points": [{"x": 0, "rgba": [1, 1, 1, 0]}]}})";
    return {{"value", v, 0, m.valueRange[1] - m.valueRange[0]}, {"|g|", g, 0, gmax}, {"curvature", k, 3, std::sqrt(3.0)}};
}

}  // namespace

TEST_F(RealScans, ClassifiedInputsAgreeOnASliceThroughEachScan) {
    VOLCAST_REQUIRE_DATA("ct_atcm_phantom_ge");
    struct Case {
        const char* scan;
        GradientMode gradient;
    };
    for (const Case& c : {Case{"mr-acr", GradientMode::DynamicCd6}, Case{"mr-acr", GradientMode::Spherical},
                          Case{"mr-acr", GradientMode::PrecomputedCd6}, Case{"mr-head", GradientMode::DynamicCd6},
                          Case{"chest", GradientMode::DynamicCd6}, Case{"ct", GradientMode::DynamicCd6}}) {
        store::StoreReader reader(store(c.scan));
        const auto& m = reader.manifest();
        RenderSettings s;
        s.lod = LOD_AUTO;
        s.width = s.height = 48;
        s.gradient = c.gradient;
        const WorldBox b = worldBox(m);
        s.camera.eye = b.centre;
        s.camera.target = {b.centre[0] + 0.1, b.centre[1] + 1, b.centre[2] + 0.2};
        s.camera.orthographicWidth = std::max(std::fabs(b.hi[0] - b.lo[0]), std::fabs(b.hi[2] - b.lo[2]));
        const int level = stream::chooseLevel(s.camera, s.width, s.height, m, LOD_AUTO);
        for (const Probe& p : probes(m, level)) {
            RenderSettings ps = s;
            if (std::string(p.name) == "curvature") {
                ps.opacityCorrection = false;  // alpha is k / sqrt(3) itself
                ps.ertThreshold = 1e-12;       // and the first sample with any ends the ray
            }
            const TransferFunction tf = parseTransferFunction(p.tf, p.name);
            const Image ref = renderReference(reader, tf, ps);
            for (TextureFilter f : {TextureFilter::Auto, TextureFilter::Shader}) {
                ps.filter = f;
                const Image gpu = vk::renderVulkan(test::vulkanContext(), reader, tf, ps);
                double worst = 0, sum = 0;
                for (size_t i = size_t(p.channel); i < gpu.rgba.size(); i += 4) {
                    const double d = std::fabs(double(gpu.rgba[i]) - double(ref.rgba[i]));
                    worst = std::max(worst, d);
                    sum += d;
                }
                std::printf("%-7s %-20s %-6s %-9s max |d| %.2g of its range (%.3g), mean %.2g\n", c.scan,
                            toString(c.gradient), toString(f), p.name, worst, worst * p.scale,
                            sum / double(gpu.rgba.size() / 4));
                // The file comment's input bounds: value and |g| relative to their ranges, the
                // curvature k itself.
                const double bound = p.channel == 3 ? 1e-3 / p.scale : (std::string(p.name) == "value" ? 1.2e-4 : 1e-4);
                EXPECT_LT(worst, bound) << c.scan << " " << toString(c.gradient) << " " << toString(f) << " "
                                        << p.name;
            }
        }
    }
}
