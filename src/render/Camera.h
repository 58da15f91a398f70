#pragma once
/// @file Camera.h
/// The camera model shared by the Vulkan ray caster and the CPU reference, its JSON form and
/// the orbit shortcuts of `volcast render`. World space is the store's (mm; patient LPS for
/// DICOM).
///
/// Ray of pixel (px, py) of a W x H image (py down), with u = 2 (px + 0.5) / W - 1 and
/// v = 1 - 2 (py + 0.5) / H:
///  - perspective: origin = eye, direction = normalize(f + u tan(fov/2) aspect r + v tan(fov/2) up')
///  - orthographic: origin = eye + u (width/2) r + v (width/2/aspect) up', direction = f
/// where f = normalize(target - eye), r = normalize(f x up), up' = r x f, aspect = W / H.
///
/// JSON: {"eye": [x, y, z], "target": [x, y, z], "up": [x, y, z], "fovYDeg": 30}
///   or  {"eye": ..., "target": ..., "up": ..., "orthographicWidth": 250}   (mm)

#include "render/Vec3.h"

#include <array>
#include <filesystem>
#include <string>

namespace volcast {

struct Camera {
    Vec3d eye{0, -500, 0};
    Vec3d target{0, 0, 0};
    Vec3d up{0, 0, 1};
    double fovYDeg = 30;           ///< perspective vertical field of view (degrees)
    double orthographicWidth = 0;  ///< > 0: orthographic with this image width (mm)

    bool orthographic() const { return orthographicWidth > 0; }
    bool operator==(const Camera&) const = default;
};

/// The camera's orthonormal basis of the file comment: forward f, right r and up' (world).
struct CameraFrame {
    Vec3d forward, right, up;
};
CameraFrame cameraFrame(const Camera& c);

/// A ray in world space (direction unit length).
struct Ray {
    Vec3d origin, direction;
};

/// The rays of one camera and image size: the camera's basis and field of view are formed
/// once (a frame asks for every pixel's ray), with the same arithmetic as cameraRay.
class CameraRays {
public:
    CameraRays(const Camera& c, int width, int height);
    /// The ray through the centre of pixel (px, py); see the file comment.
    Ray operator()(double px, double py) const;
    CameraFrame frame() const { return {mF, mR, mU}; }

private:
    Vec3d mEye, mF, mR, mU;
    double mWidth, mHeight, mAspect, mHalfWidth, mTan;
    bool mOrthographic;
};

/// The ray through the centre of pixel (px, py); see the file comment.
Ray cameraRay(const Camera& c, int width, int height, double px, double py);

/// Parses the JSON form; throws Error(Usage) naming @p sourceName and the key: unknown keys,
/// wrong types, eye == target, up parallel to the view direction, fov outside (0, 180).
Camera parseCamera(const std::string& jsonText, const std::string& sourceName);
Camera loadCamera(const std::filesystem::path& file);
std::string toJson(const Camera& c);

/// The default view of a volume whose world bounding box has centre @p centre and diagonal
/// @p diagonal (mm): looking from anterior (-y) at the centre with +z up (patient upright),
/// rotated by @p azimuthDeg about up and @p elevationDeg towards it, the bounding sphere
/// filling the view, moved closer by @p zoom (> 1 closer).
Camera orbitCamera(const Vec3d& centre, double diagonal, double azimuthDeg, double elevationDeg,
                   double zoom, double fovYDeg = 30);

}  // namespace volcast
