// The transfer-function editor's model, without a window.
#include "classify/CurveEditor.h"
#include "core/Error.h"

#include <gtest/gtest.h>

#include <cmath>

using namespace volcast;

namespace {
TransferFunction1D ramp() {
    return TransferFunction1D({{0, {0.2, 0.4, 0.6, 0.0}}, {100, {1.0, 0.8, 0.6, 1.0}}});
}
}  // namespace

TEST(CurveEditor, InsertingAPointKeepsTheCurve) {
    CurveEditor e(ramp(), -50, 150);
    const TransferFunction1D before = e.function();
    const size_t i = e.insert(30);
    EXPECT_EQ(i, 1u);
    ASSERT_EQ(e.points().size(), 3u);
    EXPECT_EQ(e.points()[1].x, 30);
    for (double x = -60; x <= 160; x += 0.5) {
        const Rgba a = before.evaluate(x), b = e.function().evaluate(x);
        EXPECT_NEAR(a.r, b.r, 1e-12);
        EXPECT_NEAR(a.a, b.a, 1e-12);
    }
    // Outside the points but inside the editor's range: a new end point, same colour there.
    EXPECT_EQ(e.insert(140), 3u);
    EXPECT_EQ(e.points().back().rgba, before.evaluate(140));
    // Beyond the range: clamped to it. On an existing point: that point, nothing added.
    EXPECT_EQ(e.insert(1e9), 4u);
    EXPECT_EQ(e.points().back().x, 150);
    EXPECT_EQ(e.insert(30 + 1e-9), 1u);
    EXPECT_EQ(e.points().size(), 5u);
}

TEST(CurveEditor, RemovingKeepsAtLeastOnePoint) {
    CurveEditor e(ramp(), 0, 100);
    EXPECT_FALSE(e.remove(7));
    EXPECT_TRUE(e.remove(0));
    ASSERT_EQ(e.points().size(), 1u);
    EXPECT_EQ(e.points()[0].x, 100);
    EXPECT_FALSE(e.remove(0));
    EXPECT_EQ(e.points().size(), 1u);
}

TEST(CurveEditor, DraggingStaysBetweenNeighboursAndInRange) {
    CurveEditor e(ramp(), -50, 150);
    e.insert(50);
    // Past the right neighbour: stops one gap short of it; opacity clamped to [0, 1].
    EXPECT_EQ(e.drag(1, 500, 2.0), 1u);
    EXPECT_DOUBLE_EQ(e.points()[1].x, 100 - e.minGap());
    EXPECT_EQ(e.points()[1].rgba.a, 1.0);
    EXPECT_EQ(e.drag(1, -500, -1.0), 1u);
    EXPECT_DOUBLE_EQ(e.points()[1].x, 0 + e.minGap());
    EXPECT_EQ(e.points()[1].rgba.a, 0.0);
    // End points move to the editor's range limits, no further.
    e.drag(0, -1e9, 0.5);
    EXPECT_EQ(e.points()[0].x, -50);
    e.drag(2, 1e9, 0.5);
    EXPECT_EQ(e.points()[2].x, 150);
    // NaN leaves a coordinate alone; a bad index changes nothing.
    e.drag(2, std::nan(""), 0.25);
    EXPECT_EQ(e.points()[2].x, 150);
    EXPECT_EQ(e.points()[2].rgba.a, 0.25);
    EXPECT_EQ(e.drag(9, 0, 0), CurveEditor::NONE);
    // Whatever the edits, the function is one the parser accepts.
    for (size_t i = 1; i < e.points().size(); ++i) EXPECT_LT(e.points()[i - 1].x, e.points()[i].x);
}

TEST(CurveEditor, ColoursAreClampedAndPickingFindsTheNearestPoint) {
    CurveEditor e(ramp(), 0, 100);
    e.setColour(1, 2.0, -1.0, std::nan(""));
    EXPECT_EQ(e.points()[1].rgba, (Rgba{1.0, 0.0, 0.6, 1.0}));
    EXPECT_EQ(e.pick(2, 0.02, 0.05), 0u);
    EXPECT_EQ(e.pick(97, 0.98, 0.05), 1u);
    EXPECT_EQ(e.pick(50, 0.5, 0.05), CurveEditor::NONE);
    EXPECT_THROW(CurveEditor(ramp(), 1, 1), Error);
}

TEST(CurveEditor, EditedFunctionsRoundTripThroughTheJsonThatRenderReads) {
    TransferFunction tf = parseTransferFunction(
        R"({"type": "thresholded", "threshold": 300,
            "data": {"points": [{"x": 300, "rgba": [1, 1, 1, 0]}, {"x": 1000, "rgba": [1, 1, 1, 0.8]}]},
            "gradient": {"points": [{"x": 0, "rgba": [0.9, 0.6, 0.5, 0]}, {"x": 400, "rgba": [0.9, 0.6, 0.5, 0.3]}]}})",
        "edited");
    CurveEditor data(tf.data, -1000, 3000);
    const size_t i = data.insert(650);
    data.drag(i, 700, 0.05);
    data.setColour(i, 0.9, 0.2, 0.1);
    tf.data = data.function();
    const TransferFunction back = parseTransferFunction(toJson(tf), "round trip");
    EXPECT_EQ(back.data, tf.data);
    EXPECT_EQ(back.gradient, tf.gradient);
    EXPECT_EQ(back.data.points()[1], (ControlPoint{700, {0.9, 0.2, 0.1, 0.05}}));
}
