// The command-line jobs that measure and show: the run-time against error sweep (study/Sweep.h),
// its Pareto front and a small real sweep on lavapipe whose measurements must order the settings
// the way their errors are known to go; the benchmarks' scratch folders; the demo's sheet.
#include "TestSupport.h"
#include "VulkanSupport.h"

#include "converters/Convert.h"
#include "core/Error.h"
#include "render/Image.h"
#include "store/StoreReader.h"
#include "study/Sweep.h"
#include "synth/Phantom.h"

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <map>

using namespace volcast;
using study::SweepPoint;
namespace fs = std::filesystem;

TEST(Sweep, ParetoFrontIsTheUndominatedSetOfEachDataset) {
    auto point = [](const char* dataset, double ms, double rmse) {
        SweepPoint p;
        p.dataset = dataset;
        p.medianMs = ms;
        p.rmse = rmse;
        return p;
    };
    std::vector<SweepPoint> points = {
        point("a", 10, 0.5), point("a", 20, 0.1), point("a", 15, 0.6),  // dominated by (10, 0.5)
        point("a", 20, 0.1),                                             // a tie: both stay
        point("a", 30, 0.1),                                             // dominated (slower, same)
        point("a", 40, 0.01), point("b", 100, 0.9),                      // alone in its dataset
    };
    study::markParetoFront(points);
    const bool expected[] = {true, true, false, true, false, true, true};
    for (size_t i = 0; i < points.size(); ++i) EXPECT_EQ(points[i].pareto, expected[i]) << i;
}

TEST(Sweep, QuickSweepMeasuresEveryFactorAgainstTheReference) {
    test::TempDir dir;
    study::SweepOptions o;
    o.quick = true;
    o.volumeSize = 48;  // two pyramid levels with 32^3 bricks: the LOD variant runs
    o.imageSize = 48;
    o.repeats = 1;
    o.out = dir / "out";
    o.scratch = dir / "scratch";
    o.command = "TestBench";
    const study::SweepResult r = study::runSweep(o, &test::vulkanContext());
    EXPECT_EQ(test::vulkanContext().validationErrors(), 0) << test::vulkanContext().lastValidationMessage();

    std::map<std::string, const SweepPoint*> byLabel;
    for (const auto& p : r.points) {
        EXPECT_EQ(p.dataset, "marschner-lobb-48");
        EXPECT_TRUE(std::isfinite(p.rmse) && std::isfinite(p.maxAbs) && std::isfinite(p.ssim));
        EXPECT_GT(p.medianMs, 0);
        EXPECT_GT(p.samples, 0);
        EXPECT_GT(p.rmse, 0);  // nothing matches a 1/8-step reference with the true gradient
        EXPECT_LE(p.ssim, 1.0);
        byLabel[p.factor + " " + p.value] = &p;
    }
    for (const char* factor : {"baseline ", "step 0.25", "step 2", "gradient precomputed-cd6",
                               "gradient precomputed-cd27", "gradient precomputed-adaptive",
                               "gradient dynamic-cd6 d=0.5", "gradient spherical n=8 r=1", "atlas r8",
                               "atlas r16", "atlas r16f", "filter hardware", "opacity correction off",
                               "opacity correction off, step 0.125", "lod 1", "brick 16", "ert 0.9"})
        ASSERT_TRUE(byLabel.count(factor)) << factor;
    auto rmse = [&](const char* label) { return byLabel.at(label)->rmse; };
    // What each factor is known to do: larger steps, a coarser level, dropping opacity
    // correction and earlier termination move away from the reference; precomputed
    // gradients of the study's better estimators move towards it.
    EXPECT_LT(rmse("step 0.25"), rmse("step 2"));
    EXPECT_LT(rmse("baseline "), rmse("lod 1"));
    EXPECT_LT(rmse("baseline "), rmse("opacity correction off, step 0.125"));
    EXPECT_LT(rmse("ert 1"), rmse("ert 0.9"));
    EXPECT_LT(rmse("gradient precomputed-adaptive"), rmse("gradient precomputed-cd6"));
    // Layout does not change the image; 16-bit atlases barely do.
    EXPECT_NEAR(rmse("brick 16"), rmse("baseline "), 1e-6);
    EXPECT_NEAR(rmse("atlas r16"), rmse("baseline "), 1e-4);
    size_t onFront = 0;
    for (const auto& p : r.points) onFront += p.pareto;
    EXPECT_GE(onFront, 1u);

    // The outputs: the table (one row per point), the reference, the worst image, the plot.
    for (const char* f : {"sweep.csv", "sweep.json", "command.txt", "reference-marschner-lobb-48.png",
                          "reference-marschner-lobb-48.exr", "worst-marschner-lobb-48.png",
                          "pareto-marschner-lobb-48.gp"})
        EXPECT_TRUE(fs::exists(o.out / f)) << f;
    if (r.plotted) {
        EXPECT_TRUE(fs::exists(o.out / "pareto-marschner-lobb-48.png"));
    }
    std::ifstream csv(o.out / "sweep.csv");
    size_t lines = 0;
    for (std::string line; std::getline(csv, line);) ++lines;
    EXPECT_EQ(lines, r.points.size() + 1);
    std::ifstream json(o.out / "sweep.json");
    const auto doc = nlohmann::json::parse(json);
    EXPECT_EQ(doc.at("command"), "TestBench");
    EXPECT_EQ(doc.at("points").size(), r.points.size());

    // An existing output folder is not replaced without force, and is left as it was.
    EXPECT_THROW(study::runSweep(o, &test::vulkanContext()), Error);
    EXPECT_TRUE(fs::exists(o.out / "sweep.csv"));
}

TEST(Bench, ConvertCreatesItsScratchFolder) {
    test::TempDir dir;
    const fs::path scratch = dir / "not" / "there";
    const test::CommandResult r =
        test::volcastCommand("bench convert --sizes 16 --repeat 1 --dir " + test::q(scratch));
    EXPECT_EQ(r.exitCode, 0) << r.output;
    EXPECT_TRUE(fs::is_directory(scratch));
    EXPECT_NE(r.output.find("\n16 "), std::string::npos) << r.output;  // the 16^3 row
}

TEST(Bench, BricksReadsEveryNonEmptyBrickOfEachStore) {
    test::TempDir dir;
    ASSERT_EQ(test::volcastCommand("convert synthetic:shepp-logan:48 --brick-size 16 -q -o " +
                                   test::q(dir / "s.volcast"))
                  .exitCode,
              0);
    const auto v1 = dir / "v1.volcast";
    auto src = synth::makeSheppLogan(16);
    ConvertOptions o;
    o.formatVersion = 1;
    convertToStore(*src, v1, o);
    const test::CommandResult r = test::volcastCommand(
        "bench bricks " + test::q(dir / "s.volcast") + " " + test::q(v1) + " --json");
    ASSERT_EQ(r.exitCode, 0) << r.output;
    const auto doc = nlohmann::json::parse(r.output.substr(r.output.find('[')));
    ASSERT_EQ(doc.size(), 2u);
    for (const auto& [row, path] : {std::pair{doc[0], dir / "s.volcast"}, std::pair{doc[1], v1}}) {
        store::StoreReader reader(path);
        EXPECT_EQ(row.at("bricks").get<int64_t>(), reader.manifest().levels[0].nonEmptyBricks);
        EXPECT_EQ(row.at("formatVersion").get<int>(), reader.manifest().formatVersion);
        EXPECT_GT(row.at("coldBricksPerSecond").get<double>(), 0);
        EXPECT_GT(row.at("warmBricksPerSecond").get<double>(), 0);
    }
}

TEST(Bench, RenderOnAStoreMeasuresFirstAndLaterFramesAgainstAConvergedReference) {
    test::TempDir dir;
    const fs::path store = dir / "s.volcast";
    ASSERT_EQ(
        test::volcastCommand("convert synthetic:shepp-logan:48 -q -o " + test::q(store)).exitCode,
        0);
    auto run = [&](const char* step) {
        const test::CommandResult r = test::volcastCommand(
            "bench render " + test::q(store) +
            " --width 40 --height 32 --repeat 2 --json --lod 0 --step " + step);
        EXPECT_EQ(r.exitCode, 0) << r.output;
        const auto doc = nlohmann::json::parse(r.output.substr(r.output.find("\n[")));
        EXPECT_EQ(doc.size(), 1u);
        return doc.at(0);
    };
    const auto coarse = run("2"), fine = run("0.25");
    for (const auto& row : {coarse, fine}) {
        EXPECT_EQ(row.at("width"), 40);
        EXPECT_EQ(row.at("height"), 32);
        const auto& v = row.at("volcast");
        // The first frame streams the bricks in, later ones find them resident: the same image.
        EXPECT_EQ(v.at("firstError"), v.at("laterError"));
        // Every upload was asked for, by the rays or for the view ahead of them, and once.
        const auto& bricks = v.at("firstStats").at("bricks");
        EXPECT_EQ(bricks.at("uploaded").get<int64_t>(),
                  bricks.at("requested").get<int64_t>() + bricks.at("prefetched").get<int64_t>());
        EXPECT_GT(bricks.at("uploaded").get<int64_t>(), 0);
        const auto& later = v.at("later");
        EXPECT_LE(later.at("minMs").get<double>(), later.at("medianMs").get<double>());
        EXPECT_LE(later.at("medianMs").get<double>(), later.at("maxMs").get<double>());
        EXPECT_GT(v.at("samples").get<int64_t>(), 0);
        EXPECT_TRUE(row.at("vtk").empty());
    }
    // Against the converged image, not one at the same settings: the error falls with the step
    // (at level 0: --lod auto takes level 1 for so small an image, whose error would dominate).
    const double coarseRmse = coarse.at("volcast").at("laterError").at("rmse").get<double>();
    const double fineRmse = fine.at("volcast").at("laterError").at("rmse").get<double>();
    EXPECT_GT(coarseRmse, 0);
    EXPECT_LT(fineRmse, 0.5 * coarseRmse);
}

namespace {
/// Mean absolute difference of two panels of a contact sheet (all four channels).
double panelDifference(const Image& sheet, int panelWidth, int a, int b) {
    double sum = 0;
    for (int y = 0; y < sheet.height; ++y)
        for (int x = 0; x < panelWidth; ++x)
            for (int c = 0; c < 4; ++c) {
                const size_t row = size_t(y) * size_t(sheet.width);
                sum += std::fabs(sheet.rgba[(row + size_t(a * panelWidth + x)) * 4 + size_t(c)] -
                                 sheet.rgba[(row + size_t(b * panelWidth + x)) * 4 + size_t(c)]);
            }
    return sum / (double(panelWidth) * sheet.height * 4);
}
}  // namespace

TEST(Demo, ShowsThePhantomUnderEachClassificationInOneCaptionedSheet) {
    test::TempDir dir;
    const test::CommandResult r =
        test::volcastCommand("demo -q --size 48 -o " + test::q(dir / "demo"));
    ASSERT_EQ(r.exitCode, 0) << r.output;
    const Image sheet = readImage(dir / "demo" / "shepp-logan.png");
    ASSERT_EQ(sheet.width, 5 * 256);
    ASSERT_EQ(sheet.height, 256);
    for (int p = 0; p < 5; ++p) {
        SCOPED_TRACE(p);
        // The phantom covers the middle of each panel; the corners are the background.
        int lit = 0, white = 0;
        for (int y = 64; y < 192; ++y)
            for (int x = 64; x < 192; ++x) {
                const float* px =
                    &sheet.rgba[(size_t(y) * size_t(sheet.width) + size_t(p * 256 + x)) * 4];
                lit += px[0] + px[1] + px[2] > 0.15f ? 1 : 0;
            }
        EXPECT_GT(lit, 128 * 128 / 10);
        // The caption: white text in the top left corner.
        for (int y = 4; y < 20; ++y)
            for (int x = 4; x < 120; ++x) {
                const float* px =
                    &sheet.rgba[(size_t(y) * size_t(sheet.width) + size_t(p * 256 + x)) * 4];
                white += px[0] > 0.9f && px[1] > 0.9f && px[2] > 0.9f ? 1 : 0;
            }
        EXPECT_GT(white, 30);
        // Each classification shows the phantom differently.
        for (int q = 0; q < p; ++q) EXPECT_GT(panelDifference(sheet, 256, p, q), 0.01) << q;
    }
}
