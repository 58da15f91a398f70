// Transfer functions (src/classify/TransferFunction.h): classification of each kind on
// hand-computed values, conservative brick skipping, the strict JSON form and the examples.
#include "classify/TransferFunction.h"
#include "core/Error.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <random>
#include <string>
#include <vector>

using namespace volcast;
using ::testing::HasSubstr;

namespace {

const double SQRT3 = std::sqrt(3.0);

TransferFunction1D ramp() {  // x 0..100: red transparent -> blue 0.5; then blue 0.5 -> 1 at 200
    return TransferFunction1D({{0, {1, 0, 0, 0}}, {100, {0, 0, 1, 0.5}}, {200, {0, 0, 1, 1}}});
}

void expectRgba(const Rgba& actual, const Rgba& expected, double maxAbsError = 1e-12) {
    EXPECT_NEAR(actual.r, expected.r, maxAbsError);
    EXPECT_NEAR(actual.g, expected.g, maxAbsError);
    EXPECT_NEAR(actual.b, expected.b, maxAbsError);
    EXPECT_NEAR(actual.a, expected.a, maxAbsError);
}

/// The message of the Error that parsing @p text throws (fails the test when none is thrown).
std::string parseError(const std::string& text) {
    try {
        parseTransferFunction(text, "t.json");
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Input) << e.what();
        return e.message();
    }
    ADD_FAILURE() << "no error for " << text;
    return "";
}

const char* POINTS =
    R"({"points": [{"x": 0, "rgba": [1, 1, 1, 0]}, {"x": 10, "rgba": [1, 1, 1, 1]}]})";

std::string withType(const std::string& type, const std::string& rest) {
    return "{\"type\": \"" + type + "\"" + (rest.empty() ? "" : ", " + rest) + "}";
}

std::filesystem::path examplesDir() {
    return std::filesystem::path(VOLCAST_SOURCE_DIR) / "tools" / "tf";
}

}  // namespace

// --- 1D functions ------------------------------------------------------------------------------

TEST(TransferFunction1D, InterpolatesLinearlyAndIsExactAtControlPoints) {
    const TransferFunction1D f = ramp();
    EXPECT_EQ(f.evaluate(0), (Rgba{1, 0, 0, 0}));
    EXPECT_EQ(f.evaluate(100), (Rgba{0, 0, 1, 0.5}));
    EXPECT_EQ(f.evaluate(200), (Rgba{0, 0, 1, 1}));
    expectRgba(f.evaluate(25), {0.75, 0, 0.25, 0.125});
    expectRgba(f.evaluate(150), {0, 0, 1, 0.75});
    EXPECT_EQ(f.domainMin(), 0);
    EXPECT_EQ(f.domainMax(), 200);
}

TEST(TransferFunction1D, IsConstantBeyondTheEnds) {
    const TransferFunction1D f = ramp();
    EXPECT_EQ(f.evaluate(-1), f.evaluate(0));
    EXPECT_EQ(f.evaluate(-1e300), f.evaluate(0));
    EXPECT_EQ(f.evaluate(-std::numeric_limits<double>::infinity()), f.evaluate(0));
    EXPECT_EQ(f.evaluate(200.5), f.evaluate(200));
    EXPECT_EQ(f.evaluate(std::numeric_limits<double>::infinity()), f.evaluate(200));
    EXPECT_EQ(f.evaluate(std::nan("")), f.evaluate(0));  // documented: NaN as below the start

    const TransferFunction1D constant({{5, {0.1, 0.2, 0.3, 0.4}}});
    for (double x : {-1e9, 0.0, 5.0, 7.0, 1e9})
        EXPECT_EQ(constant.evaluate(x), (Rgba{0.1, 0.2, 0.3, 0.4}));
}

TEST(TransferFunction1D, RejectsBadPoints) {
    EXPECT_THROW(TransferFunction1D({}), Error);
    EXPECT_THROW(TransferFunction1D({{1, {}}, {1, {}}}), Error);
    EXPECT_THROW(TransferFunction1D({{0, {0, 0, 0, 1.5}}}), Error);
    EXPECT_THROW(TransferFunction1D({{std::nan(""), {}}}), Error);
}

TEST(TransferFunction1D, ZeroOpacityOnIsExact) {
    // Transparent up to 100, ramps to 1 at 110, back to 0 at 120, transparent beyond.
    const TransferFunction1D f(
        {{0, {1, 1, 1, 0}}, {100, {1, 1, 1, 0}}, {110, {1, 1, 1, 1}}, {120, {1, 1, 1, 0}}});
    EXPECT_TRUE(f.zeroOpacityOn(-50, 100));
    EXPECT_TRUE(f.zeroOpacityOn(120, 1e6));
    EXPECT_TRUE(f.zeroOpacityOn(-std::numeric_limits<double>::infinity(), 100));
    EXPECT_FALSE(f.zeroOpacityOn(-50, 100.001));
    EXPECT_FALSE(f.zeroOpacityOn(119.9, 200));
    EXPECT_FALSE(f.zeroOpacityOn(0, 1000));  // spans the bump with both ends transparent
    EXPECT_FALSE(f.zeroOpacityOn(10, 5));    // reversed: conservative
    EXPECT_FALSE(f.zeroOpacityOn(std::nan(""), 5));
    EXPECT_FALSE(f.alwaysTransparent());
    EXPECT_TRUE(TransferFunction1D().alwaysTransparent());
}

TEST(TransferFunction1D, BakesEntriesAtEvenlySpacedPoints) {
    const TransferFunction1D f = ramp();
    const Lut1D lut = f.bake(5);  // entries at 0, 50, 100, 150, 200
    ASSERT_EQ(lut.size(), 5u);
    EXPECT_EQ(lut.domainMin, 0);
    EXPECT_EQ(lut.domainMax, 200);
    for (uint32_t i = 0; i < 5; ++i) {
        const Rgba e = f.evaluate(50.0 * i);
        EXPECT_FLOAT_EQ(lut.rgba[4 * i + 0], float(e.r));
        EXPECT_FLOAT_EQ(lut.rgba[4 * i + 3], float(e.a));
    }
    // Control points on entries: the GPU's linear filter reproduces the function.
    for (double x : {-10.0, 0.0, 12.5, 75.0, 100.0, 160.0, 200.0, 300.0})
        expectRgba(lut.sample(x), f.evaluate(x), /*maxAbsError=*/1e-7);
    // A single point bakes to a constant over a non-empty domain.
    const Lut1D c = TransferFunction1D({{3, {0.5, 0.5, 0.5, 0.5}}}).bake(4);
    EXPECT_GT(c.domainMax, c.domainMin);
    expectRgba(c.sample(100), {0.5, 0.5, 0.5, 0.5});
    EXPECT_THROW(f.bake(1), Error);
}

// --- 2D table ----------------------------------------------------------------------------------

namespace {
/// 2 x 2 cells over value [0, 100] x gradient [0, 10]: centres at value 25, 75 and gradient
/// 2.5, 7.5. Cell (0,0) black transparent, (1,0) red 0.4, (0,1) green 0.8, (1,1) blue 1.
TransferFunction2DTable table2x2() {
    return TransferFunction2DTable({0, 100}, {0, 10}, 2, 2,
                                   {0, 0, 0, 0, 1, 0, 0, 0.4, 0, 1, 0, 0.8, 0, 0, 1, 1});
}
}  // namespace

TEST(TransferFunction2DTable, IsBilinearBetweenCellCentresAndClamped) {
    const TransferFunction2DTable t = table2x2();
    expectRgba(t.lookup(25, 2.5), {0, 0, 0, 0});
    expectRgba(t.lookup(75, 7.5), {0, 0, 1, 1});
    expectRgba(t.lookup(50, 2.5), {0.5, 0, 0, 0.2});
    expectRgba(t.lookup(50, 5), {0.25, 0.25, 0.25, 0.55});
    // Clamped to the outer centres.
    expectRgba(t.lookup(-1000, 2.5), {0, 0, 0, 0});
    expectRgba(t.lookup(10, 0), {0, 0, 0, 0});
    expectRgba(t.lookup(1000, 1000), {0, 0, 1, 1});
    expectRgba(t.lookup(100, 5), {0.5, 0, 0.5, 0.7});
    expectRgba(t.lookup(std::nan(""), std::nan("")), {0, 0, 0, 0});
}

TEST(TransferFunction2DTable, ZeroOpacityOnCoversTheWeightedCells) {
    const TransferFunction2DTable t = table2x2();
    EXPECT_TRUE(t.zeroOpacityOn(0, 25, 0, 2.5));
    EXPECT_TRUE(t.zeroOpacityOn(-1e9, 25, -1e9, 2.5));
    EXPECT_FALSE(t.zeroOpacityOn(0, 25.001, 0, 2.5));
    EXPECT_FALSE(t.zeroOpacityOn(0, 25, 0, 2.6));
    EXPECT_FALSE(t.zeroOpacityOn(0, 25, 0, 2.5, /*marginCells=*/1));
    EXPECT_FALSE(t.zeroOpacityOn(30, 20, 0, 1));
    EXPECT_THROW(TransferFunction2DTable({0, 1}, {0, 1}, 2, 1, {0, 0, 0, 0}), Error);
    EXPECT_THROW(TransferFunction2DTable({1, 1}, {0, 1}, 1, 1, {0, 0, 0, 0}), Error);
}

// --- classify per kind -------------------------------------------------------------------------

namespace {
TransferFunction twoParts(TfKind kind) {
    TransferFunction tf;
    tf.kind = kind;
    tf.data = TransferFunction1D({{0, {1, 0, 0, 0}}, {100, {1, 0, 0, 0.4}}});     // red
    tf.gradient = TransferFunction1D({{0, {0, 0, 1, 0}}, {10, {0, 0, 1, 0.8}}});  // blue
    return tf;
}
}  // namespace

TEST(TransferFunction, DataAndGradient1D) {
    TransferFunction tf = twoParts(TfKind::Data1D);
    expectRgba(tf.classify(50, 10, 0), {1, 0, 0, 0.2});
    expectRgba(tf.classify(50, 0, 0), {1, 0, 0, 0.2});  // gradient ignored
    EXPECT_FALSE(tf.usesGradientMagnitude());
    tf.kind = TfKind::Gradient1D;
    expectRgba(tf.classify(0, 5, 0), {0, 0, 1, 0.4});
    expectRgba(tf.classify(99, 5, 0), {0, 0, 1, 0.4});  // value ignored
    EXPECT_TRUE(tf.usesGradientMagnitude());
    EXPECT_FALSE(tf.usesCurvature());
}

TEST(TransferFunction, ThresholdedSwitchesAtTheThreshold) {
    TransferFunction tf = twoParts(TfKind::Thresholded);
    tf.threshold = 50;
    expectRgba(tf.classify(49.9, 5, 0), {0, 0, 1, 0.4});  // below: T_g
    expectRgba(tf.classify(50, 5, 0), {1, 0, 0, 0.2});    // at: T_d
    expectRgba(tf.classify(75, 5, 0), {1, 0, 0, 0.3});
}

TEST(TransferFunction, Weighted2DMixesColoursByOpacity) {
    TransferFunction tf = twoParts(TfKind::Weighted2D);
    tf.wData = 1;
    tf.wGradient = 0.5;
    // value 50: p_d = 1 * 0.2; |grad| 7.5: p_g = 0.5 * 0.6 = 0.3; opacity 0.5;
    // colour = (0.2 * red + 0.3 * blue) / 0.5 = (0.4, 0, 0.6).
    expectRgba(tf.classify(50, 7.5, 0), {0.4, 0, 0.6, 0.5});
    // One part transparent: the other's colour unchanged (no darkening), opacity weighted.
    expectRgba(tf.classify(50, 0, 0), {1, 0, 0, 0.2});
    expectRgba(tf.classify(0, 10, 0), {0, 0, 1, 0.4});
    expectRgba(tf.classify(0, 0, 0), {0, 0, 0, 0});
    // Opacity clamps to 1.
    tf.wData = 10;
    expectRgba(tf.classify(100, 10, 0), {4.0 / 4.4, 0, 0.4 / 4.4, 1});
    tf.wGradient = 0;
    EXPECT_FALSE(tf.usesGradientMagnitude());
    expectRgba(tf.classify(50, 3, 0), {1, 0, 0, 1});
}

TEST(TransferFunction, Table2DLooksUpTheTable) {
    TransferFunction tf;
    tf.kind = TfKind::Table2D;
    tf.table = table2x2();
    expectRgba(tf.classify(50, 5, 0), {0.25, 0.25, 0.25, 0.55});
    EXPECT_TRUE(tf.usesGradientMagnitude());
}

TEST(TransferFunction, CurvatureModulatesOpacityOnly) {
    TransferFunction tf = twoParts(TfKind::CurvatureWeighted2D);
    tf.wData = 1;
    tf.wGradient = 0.5;
    tf.wCurvature = 2;
    EXPECT_TRUE(tf.usesCurvature());
    // Raw k: opacity = 2 * k * 0.5, colour as Weighted2D.
    expectRgba(tf.classify(50, 7.5, 0.3), {0.4, 0, 0.6, 0.3});
    expectRgba(tf.classify(50, 7.5, SQRT3), {0.4, 0, 0.6, 1});  // 1.73: clamped
    expectRgba(tf.classify(50, 7.5, 0), {0.4, 0, 0.6, 0});
    EXPECT_EQ(tf.classify(50, 7.5, std::nan("")).a, 0);
    // Clamped once, after modulation: w_d T_d + w_g T_g = 1.5 before clamping, 0.6 after.
    tf.wData = 5;  // p_d = 1, p_g = 0.3
    tf.wCurvature = 1;
    expectRgba(tf.classify(50, 7.5, 0.4), {1 / 1.3, 0, 0.3 / 1.3, 0.52});
    // With a decreasing map k' = (sqrt(3) - k) / sqrt(3): flat (k = sqrt(3)) vanishes.
    tf.wData = 1;
    tf.curvature.map = TransferFunction1D({{0, {1, 1, 1, 1}}, {SQRT3, {1, 1, 1, 0}}});
    EXPECT_EQ(tf.classify(50, 7.5, SQRT3).a, 0);
    expectRgba(tf.classify(50, 7.5, SQRT3 / 2), {0.4, 0, 0.6, 0.25});
    expectRgba(tf.classify(50, 7.5, 0), {0.4, 0, 0.6, 0.5});
}

// --- transparentOver ---------------------------------------------------------------------------

TEST(TransferFunction, TransparentOverIsTrueWhereItShouldBe) {
    TransferFunction tf = twoParts(TfKind::Data1D);
    EXPECT_TRUE(tf.transparentOver(-1000, 0, 0, 1e9));
    EXPECT_FALSE(tf.transparentOver(-1000, 0.5, 0, 1e9));
    tf.kind = TfKind::Gradient1D;
    EXPECT_TRUE(tf.transparentOver(-1e9, 1e9, -5, 0));
    EXPECT_FALSE(tf.transparentOver(0, 0, 0, 1));
    tf.kind = TfKind::Thresholded;
    tf.threshold = 50;
    EXPECT_TRUE(tf.transparentOver(0, 40, 0, 0));  // all below: T_g(0) = 0
    EXPECT_FALSE(tf.transparentOver(0, 40, 0, 1));
    EXPECT_FALSE(tf.transparentOver(0, 60, 0, 0));  // 50..60 uses T_d > 0
    tf.data = TransferFunction1D({{60, {1, 0, 0, 0}}, {100, {1, 0, 0, 0.4}}});
    EXPECT_TRUE(tf.transparentOver(0, 60, 0, 0));
    EXPECT_TRUE(tf.transparentOver(50, 60, 0, 1e9));  // all at/above: gradient irrelevant
    tf.kind = TfKind::Weighted2D;
    EXPECT_TRUE(tf.transparentOver(0, 60, 0, 0));
    EXPECT_FALSE(tf.transparentOver(0, 60, 0, 1));
    tf.wGradient = 0;
    EXPECT_TRUE(tf.transparentOver(0, 60, 0, 1e9));
    tf.kind = TfKind::CurvatureWeighted2D;
    tf.wGradient = 1;
    EXPECT_FALSE(tf.transparentOver(0, 60, 0, 1));
    tf.wCurvature = 0;
    EXPECT_TRUE(tf.transparentOver(0, 60, 0, 1));
    tf.wCurvature = 1;
    tf.curvature.map = TransferFunction1D({{0, {1, 1, 1, 0}}});
    EXPECT_TRUE(tf.transparentOver(-1e9, 1e9, 0, 1e9));
    EXPECT_FALSE(tf.transparentOver(10, 5, 0, 1));  // reversed range
}

namespace {

/// A random 1D function with runs of exactly transparent points.
TransferFunction1D randomFunction(std::mt19937& rng, double lo, double hi) {
    std::uniform_int_distribution<int> count(1, 6);
    std::uniform_real_distribution<double> unit(0, 1);
    std::vector<ControlPoint> points;
    const int n = count(rng);
    double x = lo + unit(rng) * (hi - lo) * 0.3;
    for (int i = 0; i < n; ++i) {
        const double a = unit(rng) < 0.5 ? 0.0 : unit(rng);
        points.push_back({x, {unit(rng), unit(rng), unit(rng), a}});
        x += 1e-3 + unit(rng) * (hi - lo) / n;
    }
    return TransferFunction1D(points);
}

TransferFunction randomTransferFunction(std::mt19937& rng) {
    std::uniform_int_distribution<int> kind(0, 5);
    std::uniform_real_distribution<double> unit(0, 1);
    TransferFunction tf;
    tf.kind = TfKind(kind(rng));
    tf.data = randomFunction(rng, 0, 100);
    tf.gradient = randomFunction(rng, 0, 10);
    tf.threshold = unit(rng) * 100;
    tf.wData = unit(rng) < 0.2 ? 0 : unit(rng) * 3;
    tf.wGradient = unit(rng) < 0.2 ? 0 : unit(rng) * 3;
    tf.wCurvature = unit(rng) < 0.2 ? 0 : unit(rng) * 3;
    if (unit(rng) < 0.5) tf.curvature.map = randomFunction(rng, 0, SQRT3);
    std::vector<double> rgba(3 * 4 * 4);
    for (size_t i = 0; i < rgba.size(); ++i)
        rgba[i] = (i % 4 == 3 && unit(rng) < 0.6) ? 0.0 : unit(rng);
    tf.table = TransferFunction2DTable({0, 100}, {0, 10}, 3, 4, rgba);
    return tf;
}

/// What the GPU computes from the baked tables (1D lookups through Lut1D::sample).
double bakedOpacity(const TransferFunction& tf, const BakedTransferFunction& b, double v, double g,
                    double k) {
    auto clamp01 = [](double x) { return !(x > 0) ? 0.0 : x < 1 ? x : 1.0; };
    const double sum = tf.wData * b.data.sample(v).a + tf.wGradient * b.gradient.sample(g).a;
    switch (tf.kind) {
        case TfKind::Data1D:
            return b.data.sample(v).a;
        case TfKind::Gradient1D:
            return b.gradient.sample(g).a;
        case TfKind::Thresholded:
            return v < tf.threshold ? b.gradient.sample(g).a : b.data.sample(v).a;
        case TfKind::Table2D:
            return tf.table.lookup(v, g).a;
        case TfKind::Weighted2D:
            return clamp01(sum);
        case TfKind::CurvatureWeighted2D:
            return clamp01(tf.wCurvature * (b.curvatureMap ? b.curvatureMap->sample(k).a : k) *
                           sum);
    }
    return 1;
}

}  // namespace

TEST(TransferFunction, TransparentOverIsConservative) {
    std::mt19937 rng(12345);
    std::uniform_real_distribution<double> v(-10, 110), g(-1, 11), unit(0, 1);
    int trueCount = 0;
    for (int trial = 0; trial < 1500; ++trial) {
        const TransferFunction tf = randomTransferFunction(rng);
        const BakedTransferFunction baked = tf.bake(64);
        double vLo = v(rng), vHi = v(rng), gLo = g(rng), gHi = g(rng);
        if (vLo > vHi) std::swap(vLo, vHi);
        if (gLo > gHi) std::swap(gLo, gHi);
        if (unit(rng) < 0.2) vHi = vLo;
        for (uint32_t lutSize : {0u, 64u}) {
            if (!tf.transparentOver(vLo, vHi, gLo, gHi, lutSize)) continue;
            trueCount += lutSize == 0;
            // Dense samples of the ranges, with their ends and the control points inside.
            std::vector<double> vs, gs;
            for (int i = 0; i <= 40; ++i) vs.push_back(vLo + (vHi - vLo) * i / 40);
            for (int i = 0; i <= 40; ++i) gs.push_back(gLo + (gHi - gLo) * i / 40);
            for (const auto& p : tf.data.points())
                if (p.x >= vLo && p.x <= vHi) vs.push_back(p.x);
            for (const auto& p : tf.gradient.points())
                if (p.x >= gLo && p.x <= gHi) gs.push_back(p.x);
            const double belowThreshold = std::nextafter(tf.threshold, -1e300);
            for (double t : {tf.threshold, belowThreshold})
                if (t >= vLo && t <= vHi) vs.push_back(t);
            for (double sv : vs)
                for (double sg : gs)
                    for (double k : {0.0, 0.7, 1.5, SQRT3}) {
                        ASSERT_EQ(tf.classify(sv, sg, k).a, 0)
                            << "kind " << toString(tf.kind) << " trial " << trial << " v " << sv
                            << " g " << sg << " k " << k;
                        if (lutSize == 0) continue;
                        // The GPU's view through the baked tables.
                        ASSERT_EQ(bakedOpacity(tf, baked, sv, sg, k), 0)
                            << "baked, kind " << toString(tf.kind) << " trial " << trial << " v "
                            << sv << " g " << sg << " k " << k;
                    }
        }
    }
    EXPECT_GT(trueCount, 100);  // the check is not vacuous
}

// --- baking ------------------------------------------------------------------------------------

TEST(TransferFunction, BakesAllParts) {
    TransferFunction tf = twoParts(TfKind::CurvatureWeighted2D);
    tf.table = table2x2();
    EXPECT_FALSE(tf.bake(16).curvatureMap.has_value());
    tf.curvature.map = TransferFunction1D({{0, {1, 1, 1, 1}}, {SQRT3, {1, 1, 1, 0}}});
    const BakedTransferFunction b = tf.bake(16);
    EXPECT_EQ(b.data.size(), 16u);
    EXPECT_EQ(b.gradient.size(), 16u);
    ASSERT_TRUE(b.curvatureMap.has_value());
    EXPECT_EQ(b.curvatureMap->domainMax, SQRT3);
    EXPECT_EQ(b.table.sizeValue, 2u);
    EXPECT_EQ(b.table.rgba.size(), 16u);
    EXPECT_FLOAT_EQ(b.table.rgba[7], 0.4f);
    EXPECT_THROW(tf.bake(0), Error);
}

// --- JSON --------------------------------------------------------------------------------------

TEST(TransferFunctionJson, ParsesEveryKind) {
    const TransferFunction t =
        parseTransferFunction(withType("thresholded", std::string("\"threshold\": 5, \"data\": ") +
                                                          POINTS + ", \"gradient\": " + POINTS),
                              "t.json");
    EXPECT_EQ(t.kind, TfKind::Thresholded);
    EXPECT_EQ(t.threshold, 5);
    EXPECT_EQ(t.data.points().size(), 2u);
    EXPECT_EQ(t.shading, ShadingParams{});  // default phong 0.2/0.7/0.3/32
    EXPECT_EQ(t.shading.model, ShadingParams::Model::Phong);

    const TransferFunction c = parseTransferFunction(
        withType("curvature", std::string("\"data\": ") + POINTS + ", \"gradient\": " + POINTS +
                                  R"(, "weights": {"curvature": 2.5}, "curvature": {"distance": 2,
                                  "map": {"points": [{"x": 1, "rgba": [0, 0, 0, 0.5]}]}},
                                  "shading": {"model": "blinn-phong", "shininess": 8})"),
        "c.json");
    EXPECT_EQ(c.kind, TfKind::CurvatureWeighted2D);
    EXPECT_EQ(c.wData, 1);
    EXPECT_EQ(c.wCurvature, 2.5);
    EXPECT_EQ(c.curvature.distance, 2);
    ASSERT_TRUE(c.curvature.map.has_value());
    EXPECT_EQ(c.curvature.map->evaluate(0).a, 0.5);
    EXPECT_EQ(c.shading.model, ShadingParams::Model::BlinnPhong);
    EXPECT_EQ(c.shading.shininess, 8);
    EXPECT_EQ(c.shading.ambient, 0.2);

    const TransferFunction tab = parseTransferFunction(
        withType("2d-table", R"("table": {"valueRange": [0, 100], "gradientRange": [0, 10],
                 "size": [2, 1], "rgba": [0, 0, 0, 0, 1, 1, 1, 1]}, "shading": {"model": "none"})"),
        "tab.json");
    EXPECT_EQ(tab.table.sizeValue(), 2u);
    EXPECT_EQ(tab.table.cell(1, 0), (Rgba{1, 1, 1, 1}));
    EXPECT_FALSE(tab.usesShading());
}

TEST(TransferFunctionJson, ReportsSyntaxErrorsWithThePosition) {
    const std::string m = parseError("{\"type\": \"data\",\n  \"data\": {x}}");
    EXPECT_THAT(m, HasSubstr("t.json: not valid JSON"));
    EXPECT_THAT(m, HasSubstr("line 2"));
    EXPECT_THAT(parseError(""), HasSubstr("not valid JSON"));
    EXPECT_THAT(parseError("[1e400]"), HasSubstr("not valid JSON"));
    EXPECT_THAT(parseError("{\"type\": \"data\"} // comment"), HasSubstr("not valid JSON"));
}

TEST(TransferFunctionJson, RejectsUnknownAndDuplicateKeys) {
    EXPECT_THAT(
        parseError(withType("data", std::string("\"data\": ") + POINTS + ", \"colour\": 1")),
        HasSubstr("t.json: colour: unknown key"));
    EXPECT_THAT(parseError(withType("data", R"("data": {"points": [{"x": 0, "rgba": [0,0,0,0],
                                               "y": 1}]})")),
                HasSubstr("t.json: data.points[0].y: unknown key (allowed: x, rgba)"));
    EXPECT_THAT(parseError(withType("data", R"("data": {"pts": []})")),
                HasSubstr("data.pts: unknown key"));
    EXPECT_THAT(parseError(withType("2d-weighted", std::string("\"data\": ") + POINTS +
                                                       ", \"gradient\": " + POINTS +
                                                       R"(, "weights": {"dat": 1})")),
                HasSubstr("weights.dat: unknown key"));
    EXPECT_THAT(parseError(withType("data", std::string("\"data\": ") + POINTS +
                                                R"(, "shading": {"model": "phong", "gloss": 1})")),
                HasSubstr("shading.gloss: unknown key"));
    EXPECT_THAT(parseError(withType("data", R"("data": {"points": [{"x": 0, "rgba": [0,0,0,0]},
                                                {"x": 1, "x": 2, "rgba": [0,0,0,0]}]})")),
                HasSubstr("t.json: data.points[1].x: duplicate key"));
    EXPECT_THAT(parseError(R"({"type": "data", "type": "gradient"})"),
                HasSubstr("t.json: type: duplicate key"));
    // Parts the type does not use are errors too.
    EXPECT_THAT(
        parseError(withType("data", std::string("\"data\": ") + POINTS + ", \"threshold\": 3")),
        HasSubstr("threshold: not used by type 'data'"));
    EXPECT_THAT(parseError(withType("2d-weighted", std::string("\"data\": ") + POINTS +
                                                       ", \"gradient\": " + POINTS +
                                                       R"(, "weights": {"curvature": 1})")),
                HasSubstr("weights.curvature: not used by type '2d-weighted'"));
}

TEST(TransferFunctionJson, RejectsNonMonotonicPoints) {
    EXPECT_THAT(
        parseError(withType("data", R"("data": {"points": [{"x": 0, "rgba": [0,0,0,0]},
                {"x": 400, "rgba": [0,0,0,0]}, {"x": 300, "rgba": [0,0,0,0]}]})")),
        HasSubstr("t.json: data.points[2].x: control points must increase (300 after 400)"));
    EXPECT_THAT(
        parseError(withType("gradient", R"("gradient": {"points": [{"x": 1, "rgba": [0,0,0,0]},
                {"x": 1, "rgba": [0,0,0,0]}]})")),
        HasSubstr("gradient.points[1].x: control points must increase (1 after 1)"));
    EXPECT_THAT(parseError(withType("data", R"("data": {"points": []})")),
                HasSubstr("data.points: needs at least one control point"));
}

TEST(TransferFunctionJson, RejectsOutOfRangeNumbers) {
    const std::string twoParts = std::string("\"data\": ") + POINTS + ", \"gradient\": " + POINTS;
    EXPECT_THAT(parseError(withType("2d-weighted", twoParts + R"(, "weights": {"data": 101})")),
                HasSubstr("weights.data: must be in [0, 100] (got 101)"));
    EXPECT_THAT(parseError(withType("2d-weighted", twoParts + R"(, "weights": {"gradient": -1})")),
                HasSubstr("weights.gradient: must be in [0, 100]"));
    EXPECT_THAT(
        parseError(withType("data", R"("data": {"points": [{"x": 0, "rgba": [0,0,1.5,0]}]})")),
        HasSubstr("data.points[0].rgba[2]: must be in [0, 1] (got 1.5)"));
    EXPECT_THAT(parseError(withType("data", R"("data": {"points": [{"x": 0, "rgba": [0,0,0]}]})")),
                HasSubstr("data.points[0].rgba: expected 4 elements, got 3"));
    EXPECT_THAT(parseError(withType("curvature", twoParts + R"(, "curvature": {"distance": 0})")),
                HasSubstr("curvature.distance: must be > 0 voxels"));
    EXPECT_THAT(parseError(withType("curvature", twoParts + R"(, "curvature": {"flatBelow": -1})")),
                HasSubstr("curvature.flatBelow: must be in [0, 1e+30] (got -1)"));
    EXPECT_THAT(parseError(withType("curvature", twoParts + R"(, "curvature": {"flatBelow": 1e40})")),
                HasSubstr("curvature.flatBelow: must be in [0, 1e+30]"));
    EXPECT_THAT(parseError(withType("data", std::string("\"data\": ") + POINTS +
                                                R"(, "shading": {"shininess": 0.5})")),
                HasSubstr("shading.shininess: must be in [1, 1000]"));
    EXPECT_THAT(parseError(withType(
                    "data", std::string("\"data\": ") + POINTS + R"(, "shading": {"ambient": 2})")),
                HasSubstr("shading.ambient: must be in [0, 1]"));
    const std::string table = R"("table": {"valueRange": [0, 1], "gradientRange": [0, 1], )";
    EXPECT_THAT(
        parseError(withType("2d-table", table + R"("size": [2, 1], "rgba": [0, 0, 0, 0]})")),
        HasSubstr("table.rgba: needs 2 x 1 x 4 = 8 numbers (got 4)"));
    EXPECT_THAT(parseError(withType("2d-table", table + R"("size": [0, 1], "rgba": []})")),
                HasSubstr("table.size[0]: must be an integer in [1, 4096] (got 0)"));
    EXPECT_THAT(parseError(withType("2d-table", table + R"("size": [1.5, 1], "rgba": []})")),
                HasSubstr("table.size[0]: expected an integer, got number"));
    EXPECT_THAT(parseError(withType("2d-table", R"("table": {"valueRange": [1, 0],
                "gradientRange": [0, 1], "size": [1, 1], "rgba": [0, 0, 0, 0]})")),
                HasSubstr("table.valueRange: must be [lo, hi] with lo < hi (got [1, 0])"));
    EXPECT_THAT(
        parseError(withType("2d-table", table + R"("size": [1, 1], "rgba": [0, 0, 0, 7]})")),
        HasSubstr("table.rgba[3]: must be in [0, 1] (got 7)"));
}

TEST(TransferFunctionJson, UnitDistanceIsOptionalAndAPositiveLength) {
    const std::string data = std::string("\"data\": ") + POINTS;
    EXPECT_FALSE(parseTransferFunction(withType("data", data), "tf.json").unitDistanceMm);
    EXPECT_EQ(parseTransferFunction(withType("data", data + R"(, "unitDistanceMm": 2.5)"), "tf.json")
                  .unitDistanceMm,
              2.5);
    for (const char* bad : {"0", "-0", "-1", "-1e-300"})
        EXPECT_THAT(parseError(withType("data", data + R"(, "unitDistanceMm": )" + bad)),
                    ::testing::StartsWith("t.json: unitDistanceMm: must be a length > 0 mm"))
            << bad;
    // JSON has no infinity; a number beyond double's range is refused, never taken as one.
    EXPECT_THAT(parseError(withType("data", data + R"(, "unitDistanceMm": 1e999)")),
                ::testing::StartsWith("t.json: "));
    EXPECT_THAT(parseError(withType("data", data + R"(, "unitDistanceMm": "1 mm")")),
                HasSubstr("unitDistanceMm: expected a number, got string"));
}

TEST(TransferFunctionJson, RelativeDomainsParseValidateAndRoundTrip) {
    const TransferFunction tf = parseTransferFunction(R"({"type": "thresholded", "threshold": 40,
        "data": {"domain": "percentile", "points": [{"x": 10, "rgba": [1, 1, 1, 0]}, {"x": 90, "rgba": [1, 1, 1, 1]}]},
        "gradient": {"domain": "normalized", "points": [{"x": 0, "rgba": [1, 1, 1, 0]}, {"x": 0.5, "rgba": [1, 1, 1, 1]}]}})",
                                                      "rel.json");
    EXPECT_EQ(tf.dataDomain, FunctionDomain::Percentile);
    EXPECT_EQ(tf.gradientDomain, FunctionDomain::Normalized);
    EXPECT_FALSE(tf.absolute());
    EXPECT_EQ(parseTransferFunction(toJson(tf), "rt.json"), tf);
    EXPECT_THAT(parseError(withType("data", R"("data": {"domain": "percentile", "points": [{"x": 101, "rgba": [1, 1, 1, 1]}]})")),
                HasSubstr("data.points[0].x: must be in [0, 100] for domain 'percentile' (got 101)"));
    EXPECT_THAT(parseError(withType("data", R"("data": {"domain": "normalized", "points": [{"x": -0.1, "rgba": [1, 1, 1, 1]}]})")),
                HasSubstr("data.points[0].x: must be in [0, 1] for domain 'normalized'"));
    EXPECT_THAT(parseError(withType("data", R"("data": {"domain": "relative", "points": [{"x": 0, "rgba": [1, 1, 1, 1]}]})")),
                HasSubstr("data.domain: unknown domain 'relative' (expected absolute, normalized or percentile)"));
    EXPECT_THAT(parseError(withType("thresholded", std::string(R"("threshold": 2, "data": {"domain": "normalized", "points": [{"x": 0, "rgba": [1, 1, 1, 1]}]}, "gradient": )") + POINTS)),
                HasSubstr("threshold: must be in [0, 1] for the data domain 'normalized' (got 2)"));
    // The curvature map has no domain (k is a number of its own).
    EXPECT_THAT(parseError(withType("curvature", std::string("\"data\": ") + POINTS + ", \"gradient\": " + POINTS +
                                                      R"(, "curvature": {"map": {"domain": "normalized", "points": [{"x": 0, "rgba": [1, 1, 1, 1]}]}})")),
                HasSubstr("curvature.map.domain: unknown key (allowed: points)"));
}

TEST(TransferFunction, RelativeDomainsResolveThroughTheScales) {
    TransferFunction tf = parseTransferFunction(R"({"type": "thresholded", "threshold": 50,
        "data": {"domain": "percentile", "points": [{"x": 10, "rgba": [1, 1, 1, 0]}, {"x": 20.25, "rgba": [1, 1, 1, 0.2]},
            {"x": 55.5, "rgba": [1, 1, 1, 0.5]}, {"x": 60, "rgba": [1, 1, 1, 1]}, {"x": 100, "rgba": [1, 1, 1, 1]}]},
        "gradient": {"domain": "normalized", "points": [{"x": 0.25, "rgba": [1, 1, 1, 0]}, {"x": 0.5, "rgba": [1, 1, 1, 1]}]}})",
                                                "rel.json");
    DomainScales s;
    s.valueRange = {-100, 300};
    for (int p = 0; p <= 100; ++p) {
        // Values: percentile p at 2p + 7, but for a plateau: percentiles 50..60 all at 107.
        s.valuePercentiles.push_back(p >= 50 && p <= 60 ? 107 : 2.0 * p + 7);
        s.gradientPercentiles.push_back(p);
    }
    const TransferFunction r = resolveDomains(tf, s);
    EXPECT_TRUE(r.absolute());
    EXPECT_DOUBLE_EQ(r.data.points()[0].x, 27);
    EXPECT_DOUBLE_EQ(r.data.points()[1].x, 47.5);  // between percentiles 20 (47) and 21 (49)
    EXPECT_DOUBLE_EQ(r.threshold, 107);
    // 55.5 and 60 both fall on the plateau: kept in order, a minimal distance apart.
    EXPECT_DOUBLE_EQ(r.data.points()[2].x, 107);
    EXPECT_GT(r.data.points()[3].x, 107);
    EXPECT_LT(r.data.points()[3].x, 107 + 1e-9);
    EXPECT_DOUBLE_EQ(r.data.points()[4].x, 207);  // percentile 100
    // Normalized gradients: fractions of the value range (400) per mm.
    EXPECT_DOUBLE_EQ(r.gradient.points()[0].x, 100);
    EXPECT_DOUBLE_EQ(r.gradient.points()[1].x, 200);
    EXPECT_EQ(resolveDomains(r, s), r);
    // Gradient percentiles: percentile p at p here.
    tf.gradientDomain = FunctionDomain::Percentile;
    EXPECT_DOUBLE_EQ(resolveDomains(tf, s).gradient.points()[1].x, 0.5);
    s.valuePercentiles.clear();
    EXPECT_THROW(resolveDomains(tf, s), Error);
    // Only the percentiles a function uses are needed.
    tf.dataDomain = FunctionDomain::Normalized;
    tf.threshold = 0.5;
    EXPECT_DOUBLE_EQ(resolveDomains(tf, s).threshold, 100);
    s.gradientPercentiles.clear();
    EXPECT_THROW(resolveDomains(tf, s), Error);
}

TEST(TransferFunctionJson, RejectsMissingPartsAndWrongTypes) {
    EXPECT_THAT(parseError("{}"), HasSubstr("t.json: type: missing"));
    EXPECT_THAT(parseError("[1, 2]"), HasSubstr("t.json: expected a JSON object at the top level"));
    EXPECT_THAT(parseError(withType("volume", "")), HasSubstr("type: unknown type 'volume'"));
    EXPECT_THAT(parseError(R"({"type": 3})"), HasSubstr("type: expected a string, got number"));
    EXPECT_THAT(parseError(withType("thresholded", std::string("\"data\": ") + POINTS +
                                                       ", \"gradient\": " + POINTS)),
                HasSubstr("threshold: missing (type 'thresholded' needs data, gradient and "
                          "threshold)"));
    EXPECT_THAT(parseError(withType("2d-weighted", std::string("\"data\": ") + POINTS)),
                HasSubstr("gradient: missing"));
    EXPECT_THAT(parseError(withType("2d-table", "")), HasSubstr("table: missing"));
    EXPECT_THAT(parseError(withType("data", "")), HasSubstr("data: missing"));
    EXPECT_THAT(parseError(withType("data", R"("data": {})")), HasSubstr("data.points: missing"));
    EXPECT_THAT(parseError(withType("data", R"("data": {"points": [{"x": 0}]})")),
                HasSubstr("data.points[0].rgba: missing"));
    EXPECT_THAT(
        parseError(withType("data", R"("data": {"points": [{"x": "0", "rgba": [0,0,0,0]}]})")),
        HasSubstr("data.points[0].x: expected a number, got string"));
    EXPECT_THAT(
        parseError(withType("data", R"("data": {"points": [{"x": true, "rgba": [0,0,0,0]}]})")),
        HasSubstr("data.points[0].x: expected a number, got boolean"));
    EXPECT_THAT(parseError(withType("data", R"("data": [1])")),
                HasSubstr("data: expected an object, got array"));
    EXPECT_THAT(parseError(withType("data", R"("data": {"points": {"x": 0}})")),
                HasSubstr("data.points: expected an array, got object"));
    EXPECT_THAT(parseError(withType("thresholded", std::string("\"data\": ") + POINTS +
                                                       ", \"gradient\": " + POINTS +
                                                       ", \"threshold\": null")),
                HasSubstr("threshold: expected a number, got null"));
    EXPECT_THAT(parseError(withType("data", std::string("\"data\": ") + POINTS +
                                                R"(, "shading": {"model": "gouraud"})")),
                HasSubstr("shading.model: unknown shading model 'gouraud'"));
    EXPECT_THAT(
        parseError(withType("data", std::string("\"data\": ") + POINTS + R"(, "description": 5)")),
        HasSubstr("description: expected a string"));
}

TEST(TransferFunctionJson, LoadReportsUnreadableFiles) {
    try {
        loadTransferFunction("/nonexistent/volcast/tf.json");
        FAIL() << "no error";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Io);
        EXPECT_THAT(e.message(), HasSubstr("/nonexistent/volcast/tf.json"));
    }
}

TEST(TransferFunctionJson, EveryExampleParsesAndRoundTrips) {
    const std::vector<std::string> expected = {"ct-bone.json", "ct-skin-bone-thresholded.json",
                                               "ct-brain-2d.json", "mr-brain-curvature.json",
                                               "ct-gradient.json"};
    for (const std::string& name : expected)
        EXPECT_TRUE(std::filesystem::exists(examplesDir() / name)) << name;
    int count = 0;
    for (const auto& entry : std::filesystem::directory_iterator(examplesDir())) {
        if (entry.path().extension() != ".json") continue;
        ++count;
        SCOPED_TRACE(entry.path().string());
        TransferFunction tf;
        ASSERT_NO_THROW(tf = loadTransferFunction(entry.path()));
        EXPECT_FALSE(tf.description.empty());
        const std::string text = toJson(tf);
        EXPECT_EQ(parseTransferFunction(text, "round-trip"), tf) << text;
        EXPECT_EQ(toJson(parseTransferFunction(text, "round-trip")), text);
    }
    EXPECT_GE(count, 5);
}

TEST(TransferFunctionJson, ExamplesMatchTheirFigures) {
    // Fig. 4(b): skin from the gradient below the threshold, bone from the data above.
    const TransferFunction skin =
        loadTransferFunction(examplesDir() / "ct-skin-bone-thresholded.json");
    EXPECT_EQ(skin.kind, TfKind::Thresholded);
    EXPECT_GT(skin.classify(-400, 800, 0).a, 0);  // skin-air surface
    EXPECT_EQ(skin.classify(40, 10, 0).a, 0);     // soft tissue inside
    EXPECT_GT(skin.classify(1000, 0, 0).a, 0);    // bone
    // Fig. 6(b): the map suppresses flat surfaces (k = sqrt(3)) and keeps curved ones.
    // Normalized: bound to a 0..255 scan, the points of the paper's 8-bit MR.
    DomainScales eightBit;
    eightBit.valueRange = {0, 255};
    const TransferFunction mr =
        resolveDomains(loadTransferFunction(examplesDir() / "mr-brain-curvature.json"), eightBit);
    ASSERT_TRUE(mr.curvature.map.has_value());
    EXPECT_NEAR(mr.data.points()[0].x, 50, 1e-3);
    EXPECT_NEAR(mr.gradient.points()[3].x, 100, 1e-3);
    EXPECT_EQ(mr.classify(100, 30, SQRT3).a, 0);
    EXPECT_GT(mr.classify(100, 30, 1.4).a, 0);
    EXPECT_TRUE(mr.usesCurvature());
}

TEST(TransferFunctionJson, RoundTripsEveryKindExactly) {
    std::mt19937 rng(7);
    for (int i = 0; i < 60; ++i) {
        TransferFunction tf = randomTransferFunction(rng);
        tf.description = i % 2 ? "a \"quoted\" description\n" : "";
        tf.threshold = tf.threshold / 3;  // not a short decimal
        tf.shading.model = ShadingParams::Model(i % 3);
        tf.shading.shininess = 1 + i * 0.1;
        if (i % 4 == 1) tf.unitDistanceMm = 0.7 + i / 3.0;
        if (i % 3 == 1) tf.curvature.flatBelow = i / 7.0;
        // Parts the kind does not use are not written, so compare what classify sees.
        const TransferFunction parsed = parseTransferFunction(toJson(tf), "rt.json");
        const TransferFunction again = parseTransferFunction(toJson(parsed), "rt.json");
        EXPECT_EQ(parsed, again);
        EXPECT_EQ(parsed.kind, tf.kind);
        EXPECT_EQ(parsed.shading, tf.shading);
        EXPECT_EQ(parsed.description, tf.description);
        EXPECT_EQ(parsed.unitDistanceMm, tf.unitDistanceMm);
        if (tf.kind == TfKind::CurvatureWeighted2D) {
            EXPECT_EQ(parsed.curvature, tf.curvature);
        }
        for (double v : {-5.0, 12.3, 50.0, 99.9})
            for (double g : {0.0, 3.3, 11.0})
                for (double k : {0.2, 1.6})
                    EXPECT_EQ(parsed.classify(v, g, k), tf.classify(v, g, k)) << toString(tf.kind);
    }
}
