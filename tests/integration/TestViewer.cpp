// The interactive viewer (src/view/Viewer.h) under Xvfb with lavapipe: scripted sessions whose
// screenshots must equal `volcast render` of the same camera and transfer function, and
// resizing, minimising and closing while bricks still stream, without validation errors (the
// viewer exits non-zero on any) and, in the ASan preset, without leaks.
#include "TestSupport.h"

#include "converters/Convert.h"
#include "render/Image.h"
#include "synth/Phantom.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>

using namespace volcast;
namespace fs = std::filesystem;
using test::q;
using test::volcastCommand;

namespace {

/// Runs `volcast view ARGS` on a virtual display.
test::CommandResult view(const std::string& args) {
    return test::shellCommand("xvfb-run -a -s '-screen 0 1024x768x24' " + std::string(VOLCAST_BINARY) +
                              " view --validation " + args);
}

class Viewer : public ::testing::Test {
protected:
    void SetUp() override {
        if (std::system("command -v xvfb-run >/dev/null 2>&1") != 0)
            FAIL() << "xvfb-run is missing: tools/setup.sh installs xvfb and xauth";
        ConvertOptions o;
        o.brickSize = 16;  // many bricks: streaming under a small budget takes many passes
        o.background = -1000.0;
        convertToStore(*synth::makeSheppLogan(64), dir / "head.volcast", o);
        tf = fs::path(VOLCAST_SOURCE_DIR) / "tools" / "tf" / "ct-bone.json";
    }
    void script(const std::string& json) { std::ofstream(dir / "script.json") << json; }

    test::TempDir dir;
    fs::path tf;
};

}  // namespace

TEST_F(Viewer, ScreenshotAfterConvergenceEqualsRender) {
    // Orbit, converge, screenshot; then a new transfer function (the editor's path: resident
    // bricks kept) and a resize, converge, screenshot again. Each must be `volcast render`'s
    // image for the camera and TF the viewer saved. With the exact filter: the viewer loads
    // bricks as its rays reach them, render the whole view at once, so bricks sit in other
    // atlas slots, and lavapipe's texture unit (what auto takes) rounds differently per slot.
    const fs::path tf2 = fs::path(VOLCAST_SOURCE_DIR) / "tools" / "tf" / "ct-skin-bone-thresholded.json";
    script(R"({"actions": [{"orbit": [30, 15]}, {"saveCamera": ")" + (dir / "cam1.json").string() +
           R"("}, {"waitConverged": true}, {"screenshot": ")" + (dir / "view1.png").string() +
           R"("}, {"tf": ")" + tf2.string() + R"("}, {"orbit": [-50, 10]}, {"resize": [150, 110]},
           {"frames": 3}, {"saveCamera": ")" + (dir / "cam2.json").string() +
           R"("}, {"saveTf": ")" + (dir / "tf2.json").string() + R"("}, {"waitConverged": true},
           {"screenshot": ")" + (dir / "view2.png").string() + R"("}, {"quit": true}]})");
    const auto r = view(q(dir / "head.volcast") + " --width 120 --height 90 --filter shader --tf " +
                        q(tf) + " --script " + q(dir / "script.json"));
    ASSERT_EQ(r.exitCode, 0) << r.output;
    ASSERT_EQ(volcastCommand("render " + q(dir / "head.volcast") + " -o " + q(dir / "render1.png") +
                             " --width 120 --height 90 --filter shader --tf " + q(tf) +
                             " --camera " + q(dir / "cam1.json"))
                  .exitCode,
              0);
    ASSERT_EQ(volcastCommand("render " + q(dir / "head.volcast") + " -o " + q(dir / "render2.png") +
                             " --width 150 --height 110 --filter shader --tf " +
                             q(dir / "tf2.json") + " --camera " + q(dir / "cam2.json"))
                  .exitCode,
              0);
    for (const char* n : {"1", "2"}) {
        const Image a = readImage(dir / (std::string("view") + n + ".png"));
        const Image b = readImage(dir / (std::string("render") + n + ".png"));
        ASSERT_EQ(a.width, b.width) << n;
        const ImageDifference d = compareImages(a, b);
        EXPECT_EQ(d.maxAbs, 0.0) << "screenshot " << n << " differs from volcast render at (" << d.worstX
                                 << ", " << d.worstY << ")";
    }
    EXPECT_EQ(readImage(dir / "view2.png").width, 150);
}

TEST_F(Viewer, ResizeMinimiseAndCloseWhileStreaming) {
    // A 1-slot-scale atlas keeps the renderer streaming for many passes; the window is resized,
    // minimised, restored and closed before the frame converges. Clean exit means no Vulkan
    // validation error; under ASan, no leak.
    script(R"({"actions": [{"frames": 2}, {"resize": [90, 70]}, {"frames": 2}, {"iconify": true},
               {"frames": 2}, {"restore": true}, {"frames": 2}, {"resize": [130, 60]}, {"frames": 1},
               {"quit": true}]})");
    const auto r = view(q(dir / "head.volcast") + " --width 100 --height 80 --tf " + q(tf) +
                        " --passes 1 --gpu-budget 512KiB --script " + q(dir / "script.json"));
    EXPECT_EQ(r.exitCode, 0) << r.output;
    EXPECT_EQ(r.output.find("validation error"), std::string::npos) << r.output;
}

TEST_F(Viewer, BadScriptIsAClearError) {
    script(R"({"actions": [{"frames": 1}, {"fly": true}]})");
    const auto r = view(q(dir / "head.volcast") + " --width 64 --script " + q(dir / "script.json"));
    EXPECT_NE(r.exitCode, 0);
    EXPECT_NE(r.output.find("script.json"), std::string::npos) << r.output;
    EXPECT_NE(r.output.find("\"fly\""), std::string::npos) << r.output;
    script(R"({"steps": []})");
    const auto r2 = view(q(dir / "head.volcast") + " --width 64 --script " + q(dir / "script.json"));
    EXPECT_NE(r2.exitCode, 0);
    EXPECT_NE(r2.output.find("expected {\"actions\""), std::string::npos) << r2.output;
}

namespace {

/// The largest difference between the window's pixels from column @p x0 on and the renderer's
/// image over black (clamped to [0, 1]: Phong highlights may exceed the opacity).
double windowError(const Image& window, const Image& render, int x0) {
    double maxRgb = 0;
    for (int y = 0; y < render.height; ++y)
        for (int x = 0; x < render.width; ++x)
            for (int c = 0; c < 3; ++c) {
                // Premultiplied over black is the colour itself.
                const double expected = std::clamp(double(render.pixel(x, y)[c]), 0.0, 1.0);
                maxRgb = std::max(maxRgb, std::fabs(double(window.pixel(x0 + x, y)[c]) - expected));
            }
    return maxRgb;
}

}  // namespace

TEST_F(Viewer, WindowShowsTheImageWithThePanelDockedBesideIt) {
    // What is on screen, read back from the swapchain. With the panel, the window is the
    // requested image plus the panel's column: the image is uncovered (the renderer's image to
    // within 8-bit sRGB rounding) and the panel draws its column. Hidden, the image takes the
    // whole window. The screenshots are EXR: exact premultiplied values.
    script(R"({"actions": [{"waitConverged": true}, {"screenshot": ")" +
           (dir / "shot.exr").string() + R"("}, {"windowShot": ")" + (dir / "panel.png").string() +
           R"("}, {"panel": false}, {"frames": 1},
           {"waitConverged": true}, {"screenshot": ")" +
           (dir / "wide.exr").string() + R"("}, {"windowShot": ")" + (dir / "bare.png").string() +
           R"("}, {"frames": 1}, {"quit": true}]})");
    const auto r = view(q(dir / "head.volcast") + " --width 400 --height 300 --tf " + q(tf) +
                        " --script " + q(dir / "script.json"));
    ASSERT_EQ(r.exitCode, 0) << r.output;
    const Image shot = readImage(dir / "shot.exr"), panel = readImage(dir / "panel.png"),
                wide = readImage(dir / "wide.exr"), bare = readImage(dir / "bare.png");
    ASSERT_EQ(shot.width, 400);
    ASSERT_EQ(shot.height, 300);
    ASSERT_GT(panel.width, 400 + 200);  // room for the panel's widgets
    ASSERT_EQ(panel.height, 300);
    EXPECT_LT(windowError(panel, shot, 0),
              0.01);  // one 8-bit sRGB step near white is 0.009 in linear
    // The panel's text and widgets: bright pixels in its column, which is black without it.
    size_t bright = 0;
    for (int y = 0; y < panel.height; ++y)
        for (int x = 400; x < panel.width; ++x)
            bright += panel.pixel(x, y)[0] + panel.pixel(x, y)[1] > 0.2;
    EXPECT_GT(bright, 2000u);
    ASSERT_EQ(wide.width, panel.width);
    ASSERT_EQ(bare.width, panel.width);
    EXPECT_LT(windowError(bare, wide, 0), 0.01);
}

TEST_F(Viewer, MovingPreviewIsOneLevelCoarserAndStillFramesAreExact) {
    // The interaction preview renders the next coarser level (what `volcast render --lod` of it
    // gives); back to still, the exact level-0 image. Presets and the panel's TF stay out. The
    // exact filter, as in ScreenshotAfterConvergenceEqualsRender.
    script(R"({"actions": [{"preview": 1}, {"waitConverged": true}, {"screenshot": ")" +
           (dir / "preview.png").string() + R"("}, {"preview": 0}, {"frames": 1}, {"waitConverged": true},
           {"screenshot": ")" + (dir / "still.png").string() + R"("}, {"saveCamera": ")" +
           (dir / "cam.json").string() + R"("}, {"quit": true}]})");
    const auto r = view(q(dir / "head.volcast") + " --width 96 --height 96 --filter shader --tf " +
                        q(tf) + " --script " + q(dir / "script.json"));
    ASSERT_EQ(r.exitCode, 0) << r.output;
    for (const char* lod : {"0", "1"}) {
        const fs::path out = dir / (std::string("render-lod") + lod + ".png");
        ASSERT_EQ(volcastCommand("render " + q(dir / "head.volcast") + " -o " + q(out) +
                                 " --width 96 --filter shader --tf " + q(tf) + " --camera " +
                                 q(dir / "cam.json") + " --lod " + lod)
                      .exitCode,
                  0);
    }
    const Image still = readImage(dir / "still.png"), preview = readImage(dir / "preview.png");
    EXPECT_EQ(compareImages(still, readImage(dir / "render-lod0.png")).maxAbs, 0.0);
    EXPECT_EQ(compareImages(preview, readImage(dir / "render-lod1.png")).maxAbs, 0.0);
    EXPECT_GT(compareImages(preview, still).rmse, 1e-3);  // the preview is visibly coarser
}
