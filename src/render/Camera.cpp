#include "render/Camera.h"

#include "core/Error.h"

#include <nlohmann/json.hpp>

#include <cmath>
#include <fstream>
#include <numbers>
#include <sstream>

namespace volcast {
namespace {

void checkFinite(const Vec3d& v, const std::string& where) {
    for (double x : v)
        if (!std::isfinite(x)) fail(ErrorCategory::Usage, where, ": not a finite vector");
}

}  // namespace

CameraFrame cameraFrame(const Camera& c) {
    CameraFrame f;
    f.forward = normalize(sub(c.target, c.eye));
    f.right = normalize(cross(f.forward, c.up));
    f.up = cross(f.right, f.forward);
    return f;
}

CameraRays::CameraRays(const Camera& c, int width, int height)
    : mEye(c.eye),
      mF(cameraFrame(c).forward),
      mR(cameraFrame(c).right),
      mU(cameraFrame(c).up),
      mWidth(width),
      mHeight(height),
      mAspect(double(width) / double(height)),
      mHalfWidth(c.orthographicWidth / 2),
      mTan(std::tan(c.fovYDeg * std::numbers::pi / 360)),
      mOrthographic(c.orthographic()) {}

Ray CameraRays::operator()(double px, double py) const {
    const double x = 2 * (px + 0.5) / mWidth - 1;
    const double y = 1 - 2 * (py + 0.5) / mHeight;
    if (mOrthographic)
        return {add(mEye, add(mul(mR, x * mHalfWidth), mul(mU, y * mHalfWidth / mAspect))), mF};
    return {mEye, normalize(add(mF, add(mul(mR, x * mTan * mAspect), mul(mU, y * mTan))))};
}

Ray cameraRay(const Camera& c, int width, int height, double px, double py) {
    return CameraRays(c, width, height)(px, py);
}

Camera parseCamera(const std::string& jsonText, const std::string& sourceName) {
    nlohmann::json j;
    try {
        j = nlohmann::json::parse(jsonText);
    } catch (const nlohmann::json::exception& e) {
        fail(ErrorCategory::Usage, sourceName, ": not valid JSON (", e.what(), ")");
    }
    if (!j.is_object()) fail(ErrorCategory::Usage, sourceName, ": a camera is a JSON object");
    Camera c;
    bool hasFov = false;
    for (auto it = j.begin(); it != j.end(); ++it) {
        const std::string key = it.key();
        const std::string where = sourceName + ": " + key;
        try {
            if (key == "eye") c.eye = it->get<Vec3d>();
            else if (key == "target") c.target = it->get<Vec3d>();
            else if (key == "up") c.up = it->get<Vec3d>();
            else if (key == "fovYDeg") c.fovYDeg = it->get<double>(), hasFov = true;
            else if (key == "orthographicWidth") c.orthographicWidth = it->get<double>();
            else
                fail(ErrorCategory::Usage, sourceName, ": unknown key '", key,
                     "' (expected eye, target, up, fovYDeg, orthographicWidth)");
        } catch (const nlohmann::json::exception&) {
            fail(ErrorCategory::Usage, where, ": wrong type");
        }
    }
    for (const char* k : {"eye", "target", "up"})
        if (!j.contains(k)) fail(ErrorCategory::Usage, sourceName, ": missing '", k, "'");
    checkFinite(c.eye, sourceName + ": eye");
    checkFinite(c.target, sourceName + ": target");
    checkFinite(c.up, sourceName + ": up");
    if (hasFov && j.contains("orthographicWidth"))
        fail(ErrorCategory::Usage, sourceName, ": give fovYDeg or orthographicWidth, not both");
    if (!(c.fovYDeg > 0 && c.fovYDeg < 180))
        fail(ErrorCategory::Usage, sourceName, ": fovYDeg must be in (0, 180)");
    if (j.contains("orthographicWidth") && !(c.orthographicWidth > 0 && std::isfinite(c.orthographicWidth)))
        fail(ErrorCategory::Usage, sourceName, ": orthographicWidth must be positive");
    const Vec3d f = sub(c.target, c.eye);
    if (length(f) == 0) fail(ErrorCategory::Usage, sourceName, ": eye and target coincide");
    if (length(cross(normalize(f), c.up)) < 1e-9 * std::max(length(c.up), 1e-300))
        fail(ErrorCategory::Usage, sourceName, ": up is parallel to the view direction");
    return c;
}

Camera loadCamera(const std::filesystem::path& file) {
    std::ifstream in(file);
    if (!in) fail(ErrorCategory::Usage, file.string(), ": cannot open");
    std::stringstream ss;
    ss << in.rdbuf();
    return parseCamera(ss.str(), file.string());
}

std::string toJson(const Camera& c) {
    nlohmann::json j = {{"eye", c.eye}, {"target", c.target}, {"up", c.up}};
    if (c.orthographic()) j["orthographicWidth"] = c.orthographicWidth;
    else j["fovYDeg"] = c.fovYDeg;
    return j.dump(2);
}

Camera orbitCamera(const Vec3d& centre, double diagonal, double azimuthDeg, double elevationDeg,
                   double zoom, double fovYDeg) {
    const double az = azimuthDeg * std::numbers::pi / 180;
    const double el = elevationDeg * std::numbers::pi / 180;
    // Anterior view (from -y), azimuth turning about +z, elevation raising the eye.
    const Vec3d dir{std::sin(az) * std::cos(el), -std::cos(az) * std::cos(el), std::sin(el)};
    const double radius = diagonal / 2;
    const double distance = radius / std::sin(fovYDeg * std::numbers::pi / 360) / zoom;
    Camera c;
    c.target = centre;
    c.eye = add(centre, mul(dir, distance));
    c.up = std::fabs(el) > 1.5 ? Vec3d{0, 1, 0} : Vec3d{0, 0, 1};
    c.fovYDeg = fovYDeg;
    return c;
}

}  // namespace volcast
