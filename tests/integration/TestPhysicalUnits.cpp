// Opacity per unit of world length (the sampling contract of render/RenderSettings.h): a ball of
// one material renders with the closed-form opacity 1 - (1 - a)^(L / u) of its chord L, on
// anisotropic, sheared and isotropic grids alike, from every direction and at every pyramid
// level, on the GPU and in the reference.
//
// The ball is the zero level set of f(x) = R^2 - |x - c|^2 (mm^2), sampled at the voxel centres
// of the grid, under a data TF of opacity a where the value is >= 0 (a ramp over [-1, 0] below).
// Its reconstruction is known in closed form. Trilinear interpolation in index space reproduces
// constants, linear and bilinear terms exactly and turns each square i_a^2 into
// i_a^2 + w_a (1 - w_a) (w_a the fractional index), so for a level whose index-to-world map has
// columns M_a the reconstruction is f_l(x) - sum_a w_a (1 - w_a) |M_a|^2, at most
// sum_a |M_a|^2 / 4 below f_l. Each pyramid level averages pairs of voxels along every axis,
// which lowers a quadratic by a quarter of the squared edge of the finer level:
// f_l = f - sum over finer levels m of sum_a |M_{m,a}|^2 / 4. A sample therefore has opacity a
// inside the sphere of radius R_in = sqrt(R^2 - those terms), opacity 0 outside
// R_out = sqrt(R^2 + 1), and at most a between them. A closed interval of length L holds
// floor(L / step) or floor(L / step) + 1 samples, so a pixel whose ray passes the centre at
// distance b has an alpha in
//   [1 - (1 - a)^((L(R_in) - step) / u), 1 - (1 - a)^((L(R_out) + step) / u)],
// L(r) = 2 sqrt(r^2 - b^2) the chord of the sphere of radius r: that band is what the tests
// require of every pixel, and of the difference between two grids' images.
#include "TestSupport.h"
#include "VulkanSupport.h"

#include "converters/Convert.h"
#include "reference/ReferenceRenderer.h"
#include "render/Geometry.h"
#include "synth/Phantom.h"
#include "vk/VkContext.h"
#include "vk/VkRenderer.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <numbers>

using namespace volcast;

namespace {

constexpr double RADIUS_MM = 50;
constexpr double OPACITY = 0.02;        // per unit distance
constexpr double RGB[3] = {0.8, 0.6, 0.4};
const Vec3d CENTRE{3.0, -7.0, 11.0};    // world mm, off the origin

/// A grid over the ball: @p spacing along unit (not necessarily orthogonal) axes @p direction
/// (row-major, columns are the i, j, k axes), about 128 mm across, centred on the ball.
struct Grid {
    const char* name;
    const char* file;
    std::array<double, 3> spacing;
    std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1};
};

const Grid ANISOTROPIC_114{"1 x 1 x 4 mm", "a114", {1, 1, 4}};
const Grid ANISOTROPIC_0521{"0.5 x 2 x 1 mm", "a0521", {0.5, 2, 1}};
// A gantry-tilt-like shear: the slice axis leans 14 degrees off the normal of the slices.
const Grid SHEARED{"1 x 1 x 4 mm sheared", "sheared", {1, 1, 4}, {1, 0, 0, 0, 1, 0.2419, 0, 0, 0.9703}};
const Grid ISOTROPIC{"1 mm isotropic", "iso", {1, 1, 1}};

std::filesystem::path makeBall(const test::TempDir& dir, const Grid& g) {
    VolumeInfo info;
    for (int a = 0; a < 3; ++a) info.dims[size_t(a)] = int64_t(std::lround(128 / g.spacing[size_t(a)]));
    info.spacingMm = g.spacing;
    info.direction = g.direction;
    info.dtype = DType::Float32;
    info.source = g.name;
    // The origin that puts the index-space centre of the box on the ball's centre.
    Affine m{};
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c)
            m[size_t(4 * r + c)] = g.direction[size_t(3 * r + c)] * g.spacing[size_t(c)];
    m[15] = 1;
    const Vec3d mid = transformVector(m, {(double(info.dims[0]) - 1) / 2, (double(info.dims[1]) - 1) / 2,
                                          (double(info.dims[2]) - 1) / 2});
    for (int r = 0; r < 3; ++r) {
        info.originMm[size_t(r)] = CENTRE[size_t(r)] - mid[size_t(r)];
        m[size_t(4 * r + 3)] = info.originMm[size_t(r)];
    }
    auto src = synth::makeFunctionSource(info, [m](int64_t i, int64_t j, int64_t k) {
        const Vec3d x = transformPoint(m, {double(i), double(j), double(k)});
        const double dx = x[0] - CENTRE[0], dy = x[1] - CENTRE[1], dz = x[2] - CENTRE[2];
        return RADIUS_MM * RADIUS_MM - (dx * dx + dy * dy + dz * dz);
    });
    ConvertOptions o;
    o.background.reset();
    const auto path = dir / (std::string(g.file) + ".volcast");
    convertToStore(*src, path, o);
    return path;
}

/// Opacity a from value 0 up (a ramp from -1), per @p unitMm when given.
TransferFunction ballTf(std::optional<double> unitMm) {
    char rgb[64];
    std::snprintf(rgb, sizeof rgb, "%g, %g, %g", RGB[0], RGB[1], RGB[2]);
    std::string json = std::string(R"({"type": "data", )") +
                       (unitMm ? "\"unitDistanceMm\": " + std::to_string(*unitMm) + ", " : "") +
                       R"("data": {"points": [{"x": -1, "rgba": [)" + rgb + R"(, 0]}, {"x": 0, "rgba": [)" +
                       rgb + ", " + std::to_string(OPACITY) + R"(]}]}, "shading": {"model": "none"}})";
    return parseTransferFunction(json, "ball TF");
}

/// An orthographic view through the ball's centre along @p dir, 120 mm wide.
Camera lookAlong(const Vec3d& dir, const Vec3d& up) {
    const double n = std::sqrt(dir[0] * dir[0] + dir[1] * dir[1] + dir[2] * dir[2]);
    Camera c;
    c.eye = {CENTRE[0] - 400 * dir[0] / n, CENTRE[1] - 400 * dir[1] / n, CENTRE[2] - 400 * dir[2] / n};
    c.target = CENTRE;
    c.up = up;
    c.orthographicWidth = 120;
    return c;
}

struct View {
    const char* name;
    Camera camera;
};

std::vector<View> views() {
    return {{"along x", lookAlong({1, 0, 0}, {0, 0, 1})},
            {"along y", lookAlong({0, 1, 0}, {0, 0, 1})},
            {"along z", lookAlong({0, 0, 1}, {0, 1, 0})},
            {"oblique", lookAlong({1, 0.6, 0.35}, {0, 0, 1})}};
}

double chord(double radius, double b) { return b < radius ? 2 * std::sqrt(radius * radius - b * b) : 0.0; }
double alphaOf(double lengthMm, double unitMm) {
    return 1 - std::pow(1 - OPACITY, std::max(lengthMm, 0.0) / unitMm);
}

/// Distance from the ball's centre to pixel (px, py)'s ray.
double impact(const RenderSettings& s, int px, int py) {
    const Ray r = cameraRay(s.camera, s.width, s.height, px, py);
    const Vec3d w{CENTRE[0] - r.origin[0], CENTRE[1] - r.origin[1], CENTRE[2] - r.origin[2]};
    const double t = w[0] * r.direction[0] + w[1] * r.direction[1] + w[2] * r.direction[2];
    return std::sqrt(std::max(w[0] * w[0] + w[1] * w[1] + w[2] * w[2] - t * t, 0.0));
}

/// Sum over the columns of @p m's linear part of their squared length over 4.
double quarterSquaredEdges(const Affine& m) {
    double sum = 0;
    for (int c = 0; c < 3; ++c)
        sum += (m[size_t(c)] * m[size_t(c)] + m[size_t(4 + c)] * m[size_t(4 + c)] +
                m[size_t(8 + c)] * m[size_t(8 + c)]) / 4;
    return sum;
}

/// The band every pixel's alpha lies in (the file comment) at @p level, and the closed form.
struct Band {
    double lo, hi, exact;
};
Band band(const store::StoreManifest& m, int level, double b, double stepMm, double unitMm) {
    double below = 0;  // how far the reconstruction may lie below f
    for (int l = 0; l <= level; ++l) below += quarterSquaredEdges(m.levels[size_t(l)].indexToWorld);
    const double rIn = std::sqrt(RADIUS_MM * RADIUS_MM - below);
    const double rOut = std::sqrt(RADIUS_MM * RADIUS_MM + 1);
    return {alphaOf(chord(rIn, b) - stepMm, unitMm),
            chord(rOut, b) > 0 ? alphaOf(chord(rOut, b) + stepMm, unitMm) : 0.0,
            alphaOf(chord(RADIUS_MM, b), unitMm)};
}

/// Float round-off of the GPU (positions, LUT entries, the texture unit's filter).
constexpr double ROUND_OFF = 2e-5;

RenderSettings viewSettings(const Camera& c, int level = 0) {
    RenderSettings s;
    s.width = s.height = 33;  // odd: the middle pixel's ray passes the ball's centre
    s.camera = c;
    s.lod = level;
    // Small enough that one sample more or less (step a (1 - alpha) / u of alpha) stays well
    // inside the 1e-3 of the closed form; the defaults otherwise.
    s.stepVoxels = 0.2;
    return s;
}

/// Checks every pixel of @p img against its band; returns the largest distance from the closed
/// form over the pixels whose rays pass within 0.8 R of the centre (for the log).
double checkBands(const Image& img, const RenderSettings& s, const store::StoreManifest& m,
                  int level, double stepMm, double unitMm) {
    double worst = 0;
    for (int y = 0; y < s.height; ++y)
        for (int x = 0; x < s.width; ++x) {
            const float* p = img.pixel(x, y);
            const double b = impact(s, x, y);
            const Band bd = band(m, level, b, stepMm, unitMm);
            EXPECT_GE(p[3], bd.lo - ROUND_OFF) << "pixel " << x << "," << y << " b " << b;
            EXPECT_LE(p[3], bd.hi + ROUND_OFF) << "pixel " << x << "," << y << " b " << b;
            for (int c = 0; c < 3; ++c) EXPECT_NEAR(p[c], RGB[c] * p[3], ROUND_OFF);  // premultiplied
            if (b <= 0.8 * RADIUS_MM) worst = std::max(worst, std::fabs(p[3] - bd.exact));
            if (::testing::Test::HasFailure()) return worst;  // one pixel's report is enough
        }
    return worst;
}

}  // namespace

TEST(PhysicalUnits, BallOpacityIsItsChordOverTheUnitFromEveryDirection) {
    test::TempDir dir;
    for (const Grid& g : {ANISOTROPIC_114, ANISOTROPIC_0521, SHEARED}) {
        store::StoreReader reader(makeBall(dir, g));
        const store::StoreManifest& m = reader.manifest();
        const double base = baseVoxelMm(m.levels[0].indexToWorld);
        EXPECT_NEAR(base, std::min({g.spacing[0], g.spacing[1], g.spacing[2]}), 1e-12) << g.name;
        // A unit of 1 mm, and the default (the shortest voxel edge: 0.5 mm on one grid).
        for (std::optional<double> unit : {std::optional<double>(1.0), std::optional<double>()}) {
            const TransferFunction tf = ballTf(unit);
            const double u = unit.value_or(base);
            for (const View& v : views()) {
                SCOPED_TRACE(std::string(g.name) + ", " + v.name + ", unit " + (unit ? "1 mm" : "default"));
                const RenderSettings s = viewSettings(v.camera);
                const double stepMm = s.stepVoxels * base;
                for (bool gpu : {true, false}) {
                    SCOPED_TRACE(gpu ? "vulkan" : "reference");
                    const Image img = gpu ? vk::renderVulkan(test::vulkanContext(), reader, tf, s)
                                          : renderReference(reader, tf, s);
                    const double worst = checkBands(img, s, m, 0, stepMm, u);
                    // The ray through the centre: the chord is the diameter.
                    const float centre = img.pixel(s.width / 2, s.height / 2)[3];
                    EXPECT_NEAR(centre, alphaOf(2 * RADIUS_MM, u), /*maxAbsError=*/1e-3);
                    std::printf("%-20s %-8s unit %-7s %-9s centre alpha %.5f (closed form "
                                "%.5f), worst |alpha - closed form| %.2g\n",
                                g.name, v.name, unit ? "1 mm" : "default", gpu ? "vulkan" : "reference",
                                centre, alphaOf(2 * RADIUS_MM, u), worst);
                    if (HasFailure()) return;
                }
            }
        }
    }
    EXPECT_EQ(test::vulkanContext().validationErrors(), 0) << test::vulkanContext().lastValidationMessage();
}

TEST(PhysicalUnits, PyramidLevelsCompositeTheSameOpticalDepth) {
    test::TempDir dir;
    // A unit other than the shortest edge, and the default unit on a grid whose shortest edge
    // is not 1 mm: neither may scale with the level.
    struct Config {
        const Grid& grid;
        std::optional<double> unit;
    };
    for (const Config& cfg : {Config{ANISOTROPIC_114, 2.5}, Config{ANISOTROPIC_0521, std::nullopt}}) {
        store::StoreReader reader(makeBall(dir, cfg.grid));
        const store::StoreManifest& m = reader.manifest();
        ASSERT_GE(m.levels.size(), 3u);
        const TransferFunction tf = ballTf(cfg.unit);
        const double base = baseVoxelMm(m.levels[0].indexToWorld);
        const double u = cfg.unit.value_or(base);
        for (int level : {1, 2}) {
            for (const View& v : views()) {
                SCOPED_TRACE(std::string(cfg.grid.name) + ", level " + std::to_string(level) + ", " + v.name);
                // The same world step at every level: the step counts edges of the level.
                RenderSettings s = viewSettings(v.camera, level);
                s.stepVoxels = std::ldexp(0.2, -level);
                const double stepMm = 0.2 * base;
                for (bool gpu : {true, false}) {
                    const Image img = gpu ? vk::renderVulkan(test::vulkanContext(), reader, tf, s)
                                          : renderReference(reader, tf, s);
                    // The coarse reconstruction's band is wider (the file comment).
                    const double worst = checkBands(img, s, m, level, stepMm, u);
                    std::printf("%-16s level %d %-8s %-9s centre alpha %.5f (closed form %.5f), worst %.2g\n",
                                cfg.grid.name, level, v.name, gpu ? "vulkan" : "reference",
                                img.pixel(s.width / 2, s.height / 2)[3], alphaOf(2 * RADIUS_MM, u), worst);
                    if (HasFailure()) return;
                }
            }
        }
    }
}

TEST(PhysicalUnits, EveryRayIsSampledAtTheSameWorldStep) {
    // A uniform medium filling the box (a constant TF): every ray of an axis view crosses the
    // 128 mm cube whole, so it takes floor(128 / step) or one more samples, along the fine
    // axes as along the coarse one, and its alpha is that of 128 mm within one sample.
    test::TempDir dir;
    const TransferFunction tf = parseTransferFunction(
        R"({"type": "data", "data": {"points": [{"x": 0, "rgba": [1, 1, 1, 0.001]}]}, "shading": {"model": "none"}})",
        "uniform medium");
    for (const Grid& g : {ANISOTROPIC_114, ANISOTROPIC_0521}) {
        store::StoreReader reader(makeBall(dir, g));
        const double base = baseVoxelMm(reader.manifest().levels[0].indexToWorld);
        for (const View& v : views()) {
            if (std::string(v.name) == "oblique") continue;  // its rays cross corners
            SCOPED_TRACE(std::string(g.name) + ", " + v.name);
            const RenderSettings s = viewSettings(v.camera);
            const double stepMm = s.stepVoxels * base;
            const double perRay = std::floor(128 / stepMm), pixels = double(s.width) * s.height;
            RenderStats gpuStats;
            RenderStats refStats;
            const Image gpu = vk::renderVulkan(test::vulkanContext(), reader, tf, s, &gpuStats);
            const Image ref = renderReference(reader, tf, s, &refStats);
            for (double samples : {double(gpuStats.samples), double(refStats.samples)}) {
                EXPECT_GE(samples, pixels * perRay);
                EXPECT_LE(samples, pixels * (perRay + 1));
            }
            // The TF names no unit: opacity per shortest edge.
            const double lo = 1 - std::pow(1 - 0.001, perRay * stepMm / base);
            const double hi = 1 - std::pow(1 - 0.001, (perRay + 1) * stepMm / base);
            for (const Image* img : {&gpu, &ref})
                for (size_t i = 3; i < img->rgba.size(); i += 4) {
                    ASSERT_GE(img->rgba[i], lo - ROUND_OFF);
                    ASSERT_LE(img->rgba[i], hi + ROUND_OFF);
                }
            std::printf("%-16s %-8s samples per ray %.2f (vulkan) %.2f (reference); 128 mm / step = %.0f\n",
                        g.name, v.name, double(gpuStats.samples) / pixels, double(refStats.samples) / pixels,
                        128 / stepMm);
        }
    }
}

TEST(PhysicalUnits, TheBaseVoxelIsTheShortestIndexAxisStepThroughTheFullMap) {
    // 2 x 2 x 1 mm voxels whose slice axis leans 30 degrees: the rows of the map are as short as
    // cos(30) = 0.87 mm, the index axes 2, 2 and 1 mm long.
    const double t = std::numbers::pi / 6;
    const Affine m{2, 0, 0, 5, 0, 2, std::sin(t), -3, 0, 0, std::cos(t), 7, 0, 0, 0, 1};
    EXPECT_DOUBLE_EQ(baseVoxelMm(m), 1.0);
    RenderSettings s;
    s.stepVoxels = 0.25;
    const RaySampling level2 = raySampling(s, baseVoxelMm(m), 2, std::nullopt);
    EXPECT_DOUBLE_EQ(level2.stepMm, 1.0);
    EXPECT_DOUBLE_EQ(level2.exponent, 1.0);  // the default unit is the level-0 edge: 1 mm
    EXPECT_DOUBLE_EQ(raySampling(s, 1.0, 0, 0.5).exponent, 0.5);
    s.opacityCorrection = false;
    EXPECT_DOUBLE_EQ(raySampling(s, 1.0, 3, 0.5).exponent, 1.0);
    EXPECT_THROW(baseVoxelMm(Affine{0, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1}), Error);
}

TEST(PhysicalUnits, AnIsotropicAndAnAnisotropicGridOfOneObjectRenderAlike) {
    test::TempDir dir;
    store::StoreReader isoReader(makeBall(dir, ISOTROPIC));
    const TransferFunction tf = ballTf(1.0);
    for (const Grid& g : {ANISOTROPIC_114, ANISOTROPIC_0521, SHEARED}) {
        store::StoreReader anisoReader(makeBall(dir, g));
        for (const View& v : views()) {
            SCOPED_TRACE(std::string(g.name) + ", " + v.name);
            const RenderSettings s = viewSettings(v.camera);
            const double stepMm = s.stepVoxels;  // the isotropic grid's edge is 1 mm
            // The same world step on the anisotropic grid, whatever its shortest edge.
            RenderSettings sa = s;
            sa.stepVoxels = stepMm / baseVoxelMm(anisoReader.manifest().levels[0].indexToWorld);
            const Image a = vk::renderVulkan(test::vulkanContext(), isoReader, tf, s);
            const Image b = vk::renderVulkan(test::vulkanContext(), anisoReader, tf, sa);
            // Each image lies in its own grid's band, so the two differ by at most the width of
            // the union of the bands.
            for (int y = 0; y < s.height; ++y)
                for (int x = 0; x < s.width; ++x) {
                    const double r = impact(s, x, y);
                    const Band bi = band(isoReader.manifest(), 0, r, stepMm, 1.0);
                    const Band ba = band(anisoReader.manifest(), 0, r, stepMm, 1.0);
                    const double bound = std::max(bi.hi, ba.hi) - std::min(bi.lo, ba.lo) + 2 * ROUND_OFF;
                    for (int c = 0; c < 4; ++c)
                        ASSERT_LE(std::fabs(a.pixel(x, y)[c] - b.pixel(x, y)[c]), bound)
                            << "pixel " << x << "," << y << " channel " << c;
                }
            const ImageDifference d = compareImages(a, b);
            std::printf("isotropic vs %-20s %-8s rmse %.3g max %.3g\n", g.name, v.name, d.rmse, d.maxAbs);
        }
    }
    EXPECT_EQ(test::vulkanContext().validationErrors(), 0) << test::vulkanContext().lastValidationMessage();
}

TEST(PhysicalUnits, TheCommandLineStatesItsUnitsAndRefusesABadOne) {
    test::TempDir dir;
    const auto store = makeBall(dir, ANISOTROPIC_0521);  // shortest voxel edge 0.5 mm
    auto writeTf = [&](const std::string& name, const std::string& unit) {
        const auto path = dir / name;
        std::ofstream(path) << R"({"type": "data", )" << unit
                            << R"("data": {"points": [{"x": 0, "rgba": [1, 1, 1, 0.02]}]}})";
        return path;
    };
    const std::string render = "render " + test::q(store) + " --width 16 --lod 0 --step 0.25 -q";
    for (const auto& [unit, expected] :
         std::vector<std::pair<std::string, double>>{{"", 0.5}, {R"("unitDistanceMm": 2.5, )", 2.5}}) {
        const auto tf = writeTf("tf.json", unit);
        const auto stats = dir / "stats.json";
        const test::CommandResult r = test::volcastCommand(
            render + " -o " + test::q(dir / "ok.png") + " --force --tf " + test::q(tf) +
            " --stats " + test::q(stats));
        ASSERT_EQ(r.exitCode, 0) << r.output;
        std::ifstream in(stats);
        const nlohmann::json j = nlohmann::json::parse(in);
        EXPECT_DOUBLE_EQ(j.at("stepMm").get<double>(), 0.125);
        EXPECT_DOUBLE_EQ(j.at("opacityUnitMm").get<double>(), expected);
    }
    for (const char* bad : {"0", "-2"}) {
        const auto tf = writeTf("bad.json", std::string(R"("unitDistanceMm": )") + bad + ", ");
        const test::CommandResult r = test::volcastCommand(render + " -o " + test::q(dir / "bad.png") +
                                                           " --tf " + test::q(tf));
        EXPECT_EQ(r.exitCode, 1) << r.output;
        EXPECT_NE(r.output.find(tf.string() + ": unitDistanceMm: must be a length > 0 mm"),
                  std::string::npos)
            << r.output;
        EXPECT_FALSE(std::filesystem::exists(dir / "bad.png"));
    }
    const test::CommandResult help = test::volcastCommand("help render");
    EXPECT_NE(help.output.find("\"unitDistanceMm\""), std::string::npos) << help.output;
    EXPECT_NE(help.output.find("--step counts the shortest voxel edge"), std::string::npos);
}
