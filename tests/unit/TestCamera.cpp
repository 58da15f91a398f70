// Camera model and its JSON form.
#include "render/Camera.h"

#include "core/Error.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>

using namespace volcast;
using testing::HasSubstr;

namespace {
std::string parseError(const std::string& json) {
    try {
        parseCamera(json, "cam.json");
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Usage);
        return e.message();
    }
    ADD_FAILURE() << "no error for " << json;
    return "";
}
}  // namespace

TEST(Camera, ParsesAndRoundTrips) {
    const Camera c = parseCamera(
        R"({"eye": [0, -500, 10], "target": [0, 0, 10], "up": [0, 0, 1], "fovYDeg": 40})", "c");
    EXPECT_EQ(c.eye[1], -500);
    EXPECT_EQ(c.fovYDeg, 40);
    EXPECT_FALSE(c.orthographic());
    const Camera back = parseCamera(toJson(c), "again");
    EXPECT_EQ(back.eye, c.eye);
    EXPECT_EQ(back.fovYDeg, c.fovYDeg);
    const Camera o = parseCamera(
        R"({"eye": [0, -500, 0], "target": [0, 0, 0], "up": [0, 0, 1], "orthographicWidth": 250})", "o");
    EXPECT_TRUE(o.orthographic());
}

TEST(Camera, RejectsBadJsonWithClearErrors) {
    EXPECT_THAT(parseError("{"), HasSubstr("not valid JSON"));
    EXPECT_THAT(parseError(R"({"eye": [0, 0, 1], "target": [0, 0, 0], "up": [0, 1, 0], "zoom": 2})"),
                HasSubstr("unknown key 'zoom'"));
    EXPECT_THAT(parseError(R"({"eye": [0, 0, 1], "target": [0, 0, 0]})"), HasSubstr("missing 'up'"));
    EXPECT_THAT(parseError(R"({"eye": [1, 1, 1], "target": [1, 1, 1], "up": [0, 0, 1]})"),
                HasSubstr("coincide"));
    EXPECT_THAT(parseError(R"({"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 0, 1]})"),
                HasSubstr("parallel"));
    EXPECT_THAT(parseError(R"({"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0], "fovYDeg": 180})"),
                HasSubstr("fovYDeg"));
    EXPECT_THAT(parseError(R"({"eye": "here", "target": [0, 0, 0], "up": [0, 1, 0]})"),
                HasSubstr("eye: wrong type"));
    EXPECT_THAT(parseError(R"({"eye": [0, 0, 5], "target": [0, 0, 0], "up": [0, 1, 0],
                             "fovYDeg": 30, "orthographicWidth": 10})"),
                HasSubstr("not both"));
}

TEST(Camera, RaysFollowTheDocumentedModel) {
    Camera c;
    c.eye = {0, -10, 0};
    c.target = {0, 0, 0};
    c.up = {0, 0, 1};
    c.fovYDeg = 90;
    // The top-left pixel centre of a 2x2 image: u = -0.5, v = +0.5, tan(45 deg) = 1.
    const Ray r = cameraRay(c, 2, 2, 0, 0);
    const double n = std::sqrt(0.25 + 1 + 0.25);
    EXPECT_NEAR(r.direction[0], -0.5 / n, 1e-12);
    EXPECT_NEAR(r.direction[1], 1 / n, 1e-12);
    EXPECT_NEAR(r.direction[2], 0.5 / n, 1e-12);
    c.orthographicWidth = 4;
    const Ray o = cameraRay(c, 2, 2, 1, 1);  // u = +0.5, v = -0.5
    EXPECT_NEAR(o.origin[0], 1.0, 1e-12);
    EXPECT_NEAR(o.origin[2], -1.0, 1e-12);
    EXPECT_NEAR(o.direction[1], 1.0, 1e-12);
}

TEST(Camera, OrbitFramesTheVolume) {
    const Camera c = orbitCamera({10, 20, 30}, 200, 0, 0, 1.0, 30);
    // Anterior view: eye on -y, looking at the centre, bounding sphere tangent to the frustum.
    EXPECT_NEAR(c.eye[0], 10, 1e-9);
    EXPECT_NEAR(c.eye[1], 20 - 100 / std::sin(15 * M_PI / 180), 1e-9);
    EXPECT_EQ(c.up, (Vec3d{0, 0, 1}));
}
