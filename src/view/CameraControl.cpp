#include "view/CameraControl.h"

#include "render/Vec3.h"

#include <GLFW/glfw3.h>
#include <imgui.h>

#include <algorithm>
#include <cmath>
#include <numbers>

namespace volcast::view {
namespace {

constexpr double DEG = std::numbers::pi / 180;

double clampElevation(double e) {
    return std::clamp(e, -89.0, 89.0);
}

}  // namespace

void Orbit::from(const Camera& c) {
    focal = c.target;
    const Vec3d d = sub(c.eye, c.target);
    distance = length(d);
    // Angles about +z (patient head-foot): azimuth from -y (anterior), elevation up.
    elevation = std::asin(std::clamp(d[2] / distance, -1.0, 1.0)) / DEG;
    azimuth = std::atan2(d[0], -d[1]) / DEG;
    fovYDeg = c.fovYDeg;
}

Camera Orbit::camera() const {
    const double a = azimuth * DEG, e = elevation * DEG;
    const Vec3d d{std::sin(a) * std::cos(e), -std::cos(a) * std::cos(e), std::sin(e)};
    Camera c;
    c.target = focal;
    c.eye = add(focal, mul(d, distance));
    // Up: +z tilted with the elevation so that it is never parallel to the view.
    c.up = {-std::sin(a) * std::sin(e), std::cos(a) * std::sin(e), std::cos(e)};
    c.fovYDeg = fovYDeg;
    return c;
}

void Orbit::pan(double dx, double dy, int height) {
    const Camera c = camera();
    const Vec3d right = normalize(cross(sub(c.target, c.eye), c.up));
    const double mmPerPixel = 2 * distance * std::tan(fovYDeg * DEG / 2) / height;
    focal = add(focal, add(mul(right, -dx * mmPerPixel), mul(c.up, dy * mmPerPixel)));
}

CameraControl::CameraControl(const Camera& initial)
    : mInitial(initial),
      mCamera(initial),
      mLastMove(std::chrono::steady_clock::now() - std::chrono::seconds(1)) {
    mOrbit.from(initial);
}

void CameraControl::set(const Camera& c) {
    mCamera = c;
    mOrbit.from(c);
}

void CameraControl::orbitBy(double dAzimuthDeg, double dElevationDeg) {
    mOrbit.azimuth += dAzimuthDeg;
    mOrbit.elevation = clampElevation(mOrbit.elevation + dElevationDeg);
    mCamera = mOrbit.camera();
}

bool CameraControl::handleInput(GLFWwindow* window, int viewHeight) {
    const bool mouse = handleMouse(window, viewHeight);
    const bool keys = handleKeys();
    if (!mouse && !keys) return false;
    moved();
    return true;
}

bool CameraControl::interacting() const {
    return std::chrono::steady_clock::now() - mLastMove < std::chrono::milliseconds(150);
}

bool CameraControl::handleMouse(GLFWwindow* window, int viewHeight) {
    double mx, my;
    glfwGetCursorPos(window, &mx, &my);
    const double dx = mx - mLastX, dy = my - mLastY;
    mLastX = mx, mLastY = my;
    const ImGuiIO& io = ImGui::GetIO();
    if (io.WantCaptureMouse) return false;  // over the panel
    auto down = [&](int button) { return glfwGetMouseButton(window, button) == GLFW_PRESS; };
    const bool left = down(GLFW_MOUSE_BUTTON_LEFT), middle = down(GLFW_MOUSE_BUTTON_MIDDLE),
               right = down(GLFW_MOUSE_BUTTON_RIGHT);
    const bool shift = glfwGetKey(window, GLFW_KEY_LEFT_SHIFT) == GLFW_PRESS ||
                       glfwGetKey(window, GLFW_KEY_RIGHT_SHIFT) == GLFW_PRESS;
    bool changed = false;
    if ((dx != 0 || dy != 0) && (left || middle || right)) {
        if ((left && shift) || middle) {
            mOrbit.pan(dx, dy, viewHeight);
        } else if (left) {
            mOrbit.azimuth -= 0.4 * dx;
            mOrbit.elevation = clampElevation(mOrbit.elevation + 0.4 * dy);
        } else {
            mOrbit.distance *= std::exp(0.01 * dy);
        }
        changed = true;
    }
    if (io.MouseWheel != 0) {
        mOrbit.distance *= std::exp(-0.1 * io.MouseWheel);
        changed = true;
    }
    return changed;
}

bool CameraControl::handleKeys() {
    const ImGuiIO& io = ImGui::GetIO();
    if (io.WantCaptureKeyboard) return false;
    auto pressed = [](int key) { return ImGui::IsKeyPressed(key, false); };
    const bool shift = io.KeyShift;
    bool changed = false;
    auto look = [&](double azimuth, double elevation) {
        mOrbit.azimuth = azimuth, mOrbit.elevation = elevation, changed = true;
    };
    if (pressed(GLFW_KEY_R)) mOrbit.from(mInitial), changed = true;
    if (pressed(GLFW_KEY_X)) look(shift ? -90 : 90, 0);
    if (pressed(GLFW_KEY_Y)) look(shift ? 180 : 0, 0);
    if (pressed(GLFW_KEY_Z)) look(0, shift ? -89 : 89);
    return changed;
}

void CameraControl::moved() {
    mCamera = mOrbit.camera();
    mLastMove = std::chrono::steady_clock::now();
}

}  // namespace volcast::view
