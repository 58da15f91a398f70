#include "stream/Lod.h"

#include "core/Error.h"
#include "render/RenderSettings.h"

#include <algorithm>
#include <cmath>

namespace volcast::stream {
namespace {

/// The eight corners of [lo, hi] in world space, relative to the eye, in camera coordinates
/// (x right, y up, z forward).
std::array<Vec3d, 8> cameraCorners(const Camera& c, const Affine& indexToWorld, const Vec3d& lo,
                                   const Vec3d& hi) {
    const CameraFrame fr = cameraFrame(c);
    std::array<Vec3d, 8> out;
    for (int i = 0; i < 8; ++i) {
        const Vec3d p{(i & 1) ? hi[0] : lo[0], (i & 2) ? hi[1] : lo[1], (i & 4) ? hi[2] : lo[2]};
        const Vec3d w = transformPoint(indexToWorld, p);
        const Vec3d q{w[0] - c.eye[0], w[1] - c.eye[1], w[2] - c.eye[2]};
        out[size_t(i)] = {dot(q, fr.right), dot(q, fr.up), dot(q, fr.forward)};
    }
    return out;
}

double voxelSize(const Affine& m) {
    double s = 0;
    for (int a = 0; a < 3; ++a)
        s = std::max(s,
                     std::sqrt(m[size_t(a)] * m[size_t(a)] + m[size_t(4 + a)] * m[size_t(4 + a)] +
                               m[size_t(8 + a)] * m[size_t(8 + a)]));
    return s;
}

}  // namespace

double pixelFootprint(const Camera& c, int width, int height, double depth) {
    if (c.orthographic()) return c.orthographicWidth / double(width);
    return 2.0 * std::max(depth, 0.0) * std::tan(c.fovYDeg * M_PI / 360.0) / double(height);
}

int chooseLevel(const Camera& c, int width, int height, const std::vector<LevelGeometry>& levels,
                int lod) {
    if (levels.empty()) fail(ErrorCategory::Usage, "the store has no levels");
    if (lod != LOD_AUTO) {
        if (lod < 0 || size_t(lod) >= levels.size())
            fail(ErrorCategory::Usage, optionName("lod"), " ", lod, ": the store has levels 0..",
                 levels.size() - 1);
        return lod;
    }
    const LevelGeometry& g = levels[0];
    const Vec3d lo{-0.5, -0.5, -0.5};
    const Vec3d hi{double(g.dims[0]) - 0.5, double(g.dims[1]) - 0.5, double(g.dims[2]) - 0.5};
    double nearest = 1e300;
    for (const Vec3d& q : cameraCorners(c, g.indexToWorld, lo, hi))
        nearest = std::min(nearest, q[2]);
    const double footprint = pixelFootprint(c, width, height, nearest);
    int level = 0;
    for (size_t l = 1; l < levels.size(); ++l)
        if (voxelSize(levels[l].indexToWorld) <= footprint) level = int(l);
    return level;
}

bool boxInFrustum(const Camera& c, int width, int height, const Affine& indexToWorld,
                  const Vec3d& lo, const Vec3d& hi) {
    const auto q = cameraCorners(c, indexToWorld, lo, hi);
    const double aspect = double(width) / double(height);
    // Each side as a(x, y, z) <= 0 for points inside; the box is outside when all corners are
    // outside one side.
    auto allOutside = [&](auto outside) { return std::all_of(q.begin(), q.end(), outside); };
    if (allOutside([](const Vec3d& p) { return p[2] < 0; })) return false;
    if (c.orthographic()) {
        const double hw = c.orthographicWidth / 2, hh = hw / aspect;
        return !(allOutside([&](const Vec3d& p) { return p[0] > hw; }) ||
                 allOutside([&](const Vec3d& p) { return p[0] < -hw; }) ||
                 allOutside([&](const Vec3d& p) { return p[1] > hh; }) ||
                 allOutside([&](const Vec3d& p) { return p[1] < -hh; }));
    }
    const double ty = std::tan(c.fovYDeg * M_PI / 360.0), tx = ty * aspect;
    return !(allOutside([&](const Vec3d& p) { return p[0] > tx * p[2]; }) ||
             allOutside([&](const Vec3d& p) { return -p[0] > tx * p[2]; }) ||
             allOutside([&](const Vec3d& p) { return p[1] > ty * p[2]; }) ||
             allOutside([&](const Vec3d& p) { return -p[1] > ty * p[2]; }));
}

std::vector<LevelGeometry> levelGeometry(const store::StoreManifest& m) {
    std::vector<LevelGeometry> levels;
    for (const store::LevelInfo& l : m.levels) levels.push_back({l.layout.dims, l.indexToWorld});
    return levels;
}

int chooseLevel(const Camera& camera, int width, int height, const store::StoreManifest& m,
                int lod) {
    return chooseLevel(camera, width, height, levelGeometry(m), lod);
}

std::vector<int64_t> bricksInFrustum(const Camera& camera, int width, int height,
                                     const store::StoreManifest& m, int level) {
    const store::LevelInfo& info = m.levels[size_t(level)];
    const store::LevelLayout& L = info.layout;
    const int B = m.brickSize;
    std::vector<int64_t> in;
    int64_t index = 0;
    for (int64_t z = 0; z < L.bricks[2]; ++z)
        for (int64_t y = 0; y < L.bricks[1]; ++y)
            for (int64_t x = 0; x < L.bricks[0]; ++x) {
                const Vec3d lo{double(x * B) - 0.5, double(y * B) - 0.5, double(z * B) - 0.5};
                const Vec3d hi{double(std::min((x + 1) * B, L.dims[0])) - 0.5,
                               double(std::min((y + 1) * B, L.dims[1])) - 0.5,
                               double(std::min((z + 1) * B, L.dims[2])) - 0.5};
                if (boxInFrustum(camera, width, height, info.indexToWorld, lo, hi))
                    in.push_back(index);
                ++index;
            }
    return in;
}

}  // namespace volcast::stream
