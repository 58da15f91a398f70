#pragma once
/// @file CameraControl.h
/// The viewer's camera under the mouse and keys (ParaView / 3D Slicer conventions): an orbit
/// about a focal point (distance, azimuth and elevation about +z, the patient's head-foot axis),
/// and the exact camera given by a file or script until the user moves it.

#include "render/Camera.h"

#include <chrono>

struct GLFWwindow;

namespace volcast::view {

/// Orbit camera state: a focal point, a distance, azimuth/elevation angles in degrees.
struct Orbit {
    Vec3d focal{0, 0, 0};
    double distance = 1, azimuth = 0, elevation = 0, fovYDeg = 30;

    /// The orbit through @p c's eye about its target (the up vector is recomputed).
    void from(const Camera& c);
    Camera camera() const;
    /// Screen-space pan by (dx, dy) pixels of a view @p height pixels high.
    void pan(double dx, double dy, int height);
};

class CameraControl {
public:
    explicit CameraControl(const Camera& initial);

    /// The camera to render: exactly the one set last, or the orbit's once the user moved.
    const Camera& camera() const { return mCamera; }
    void set(const Camera& c);
    /// Turns the orbit by the given angles (degrees; the elevation stays within +-89).
    void orbitBy(double dAzimuthDeg, double dElevationDeg);

    /// Mouse (left: orbit; shift + left or middle: pan; right or wheel: zoom) and keys (r resets;
    /// x, y, z look along an axis, shift the opposite side), unless the overlay has them. The
    /// view is @p viewHeight pixels high. Returns true when the camera moved.
    bool handleInput(GLFWwindow* window, int viewHeight);
    /// Whether the camera moved in the last 150 ms (the viewer previews a coarser level then).
    bool interacting() const;

private:
    bool handleMouse(GLFWwindow* window, int viewHeight);
    bool handleKeys();
    void moved();

    Orbit mOrbit;
    Camera mInitial, mCamera;
    double mLastX = 0, mLastY = 0;
    std::chrono::steady_clock::time_point mLastMove;
};

}  // namespace volcast::view
