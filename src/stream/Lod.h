#pragma once
/// @file Lod.h
/// Which pyramid level a view needs, and which bricks it can see. Shared by the Vulkan path
/// (streaming, stats) and the CPU reference, so both render the same level.
///
/// The automatic rule (`--lod auto`): the coarsest level whose voxels are no larger than one
/// pixel at the nearest point of the volume. A pixel's footprint at depth z along the view
/// direction is 2 z tan(fovY / 2) / height (perspective) or orthographicWidth / width; the
/// nearest depth is the smallest depth of the volume box's eight corners (exact for a box and
/// a linear depth), and a level's voxel size is its longest voxel edge in world units. A box
/// reaching behind the eye gives level 0. Far away, or for small images, coarse levels are
/// chosen; close up, the full resolution.

#include "render/Camera.h"
#include "render/Geometry.h"
#include "store/Manifest.h"

#include <cstdint>
#include <vector>

namespace volcast::stream {

/// What the level choice needs of a pyramid level.
struct LevelGeometry {
    std::array<int64_t, 3> dims{};
    Affine indexToWorld{};  ///< row-major, voxel centres
};

/// Level for setting @p lod: a level index (checked against @p levels: Error(Usage)), or
/// LOD_AUTO for the rule above.
int chooseLevel(const Camera& camera, int width, int height,
                const std::vector<LevelGeometry>& levels, int lod);
/// The same for the levels of a store.
int chooseLevel(const Camera& camera, int width, int height, const store::StoreManifest& m,
                int lod);
/// What chooseLevel needs of each of @p m's levels.
std::vector<LevelGeometry> levelGeometry(const store::StoreManifest& m);

/// World-space size of one pixel at depth @p depth (mm along the view direction).
double pixelFootprint(const Camera& camera, int width, int height, double depth);

/// Conservative frustum test of the index-space box [lo, hi] under @p indexToWorld: false only
/// when the box lies wholly outside one side of the view frustum (or behind the eye).
bool boxInFrustum(const Camera& camera, int width, int height, const Affine& indexToWorld,
                  const Vec3d& lo, const Vec3d& hi);

/// Bricks of @p level of @p m whose voxel boxes pass boxInFrustum: their indices in the level,
/// (z * bricksY + y) * bricksX + x, ascending.
std::vector<int64_t> bricksInFrustum(const Camera& camera, int width, int height,
                                     const store::StoreManifest& m, int level);

}  // namespace volcast::stream
