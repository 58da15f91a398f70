// Camera model and its JSON form; image metrics.
#include "render/Camera.h"
#include "render/Image.h"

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

TEST(ImageMetrics, SsimAndPsnrFollowTheirDefinitions) {
    auto constant = [](int w, int h, float v) {
        Image im{w, h, std::vector<float>(size_t(4 * w * h), v)};
        return im;
    };
    // Constant images: variances and covariance vanish, so SSIM = (2xy + C1) / (x^2 + y^2 + C1).
    const double x = 0.3, y = 0.5, c1 = 1e-4;
    EXPECT_NEAR(structuralSimilarity(constant(20, 17, float(x)), constant(20, 17, float(y))),
                (2 * x * y + c1) / (x * x + y * y + c1), 1e-7);
    // Equal images: 1; added noise lowers it monotonically; it is symmetric.
    Image a = constant(40, 30, 0);
    for (size_t i = 0; i < a.rgba.size(); ++i) a.rgba[i] = float(0.5 + 0.4 * std::sin(0.37 * double(i)));
    EXPECT_NEAR(structuralSimilarity(a, a), 1.0, 1e-12);
    double last = 1.0;
    for (double sigma : {0.01, 0.05, 0.2}) {
        Image b = a;
        uint32_t state = 1;
        for (float& v : b.rgba) {
            state = state * 1664525u + 1013904223u;
            v += float(sigma * (double(state >> 8) / double(1 << 24) - 0.5) * 3.4641);  // sd sigma
        }
        const double s = structuralSimilarity(a, b);
        EXPECT_LT(s, last) << sigma;
        EXPECT_NEAR(s, structuralSimilarity(b, a), 1e-12);
        last = s;
        // PSNR of a known RMSE.
        const ImageDifference d = compareImages(a, b);
        EXPECT_NEAR(psnr(d), -20 * std::log10(d.rmse), 1e-12);
    }
    EXPECT_TRUE(std::isinf(psnr(compareImages(a, a))));
    EXPECT_THROW(structuralSimilarity(a, constant(4, 4, 0)), Error);
}
