#pragma once
/// @file StoreSchema.h
/// The brick-store schema: the one thing the converter and the renderer share.
///
/// A store is a folder:
///     manifest.json            geometry, channels, levels, chunks, metadata, and the size and
///                              checksum of every other file (StoreManifest, Integrity.h)
///     summary.vdb              per level and channel, brick-resolution FloatGrids of the
///                              min/max of each brick ("L0/density_min", ...); a brick that is
///                              absent there is empty: every voxel is background
///     L<level>/c_<x>_<y>_<z>.vdb   one chunk: a regular OpenVDB file holding one grid per
///                              non-empty brick and channel, named "<channel>@<bx>,<by>,<bz>"
/// Every grid of a level shares that level's index-to-world transform, so the brick grids of
/// a channel merge into one ordinary grid (volcast export). A reader reads a brick's chunk
/// file whole, checks it and keeps it in a bounded cache, so bytes read grow with the chunks a
/// view touches, not with the store; chunks are written independently and in parallel.
///
/// Levels: level 0 is the scan; level l+1 halves level l (ceil) with a 2x2x2 box filter
/// (edge voxels replicated at odd sizes) until a level fits in one brick. Voxel (i, j, k) of
/// level l is the centre of level-0 voxels [2^l i, 2^l (i + 1)), i.e. spacing * 2^l and an
/// origin offset of (2^l - 1) / 2 level-0 voxels.

#include <array>
#include <cstdint>
#include <string>
#include <vector>

namespace volcast::store {

constexpr const char* FORMAT_NAME = "volcast-brick-store";
/// Version 2 stores no gradient-magnitude grids: it is derived from the gradient channel when
/// a store has one, and its per-brick ranges and percentiles stay in the summary and manifest.
/// Version 1 stores (with those grids) are read as before.
constexpr int FORMAT_VERSION = 2;
constexpr const char* MANIFEST_FILE = "manifest.json";
constexpr const char* SUMMARY_FILE = "summary.vdb";

enum class Channel { Density, GradientMagnitude, Gradient };
constexpr int CHANNEL_COUNT = 3;

/// "density", "gradient_magnitude", "gradient" (the OpenVDB grid-name stem).
const char* channelName(Channel c);
/// Inverse of channelName; throws Error(Format) for an unknown name.
Channel parseChannel(const std::string& name);
/// Values per voxel: 1, or 3 for the gradient.
int channelComponents(Channel c);
/// Physical unit of a channel given the density unit: "HU", "HU/mm", ...
std::string channelUnits(Channel c, const std::string& densityUnits);

using Index3 = std::array<int64_t, 3>;

/// The voxel, brick and chunk grid of one level.
struct LevelLayout {
    int level = 0;
    Index3 dims{};    ///< voxels
    Index3 bricks{};  ///< bricks per axis (ceil(dims / brickSize))
    Index3 chunks{};  ///< chunks per axis (ceil(bricks / chunkBricks))
    int64_t brickCount() const { return bricks[0] * bricks[1] * bricks[2]; }
    int64_t chunkCount() const { return chunks[0] * chunks[1] * chunks[2]; }
    int64_t voxelCount() const { return dims[0] * dims[1] * dims[2]; }
};

/// The levels of a pyramid over @p dims0 (see the file comment); @p pyramid false gives only
/// level 0.
std::vector<LevelLayout> makeLevels(const Index3& dims0, int brickSize, const Index3& chunkBricks,
                                    bool pyramid);

/// Voxel extent of brick @p brick of @p layout (brickSize, less at the far faces).
Index3 brickExtent(const LevelLayout& layout, int brickSize, const Index3& brick);

/// Grid name of one brick of one channel: "density@3,1,0".
std::string brickGridName(Channel c, const Index3& brick);
/// Chunk file path relative to the store: "L0/c_1_2_0.vdb".
std::string chunkPath(int level, const Index3& chunk);
/// Name of a summary grid: "L2/gradient_magnitude_max".
std::string summaryGridName(int level, Channel c, bool max);

/// The chunk holding @p brick.
inline Index3 chunkOf(const Index3& brick, const Index3& chunkBricks) {
    return {brick[0] / chunkBricks[0], brick[1] / chunkBricks[1], brick[2] / chunkBricks[2]};
}

/// Validation of user-chosen layouts (Error(Usage)): brick size a multiple of 8 (the OpenVDB
/// leaf) in [8, 256]; chunk bricks in [1, 64] per axis.
void validateLayout(int brickSize, const Index3& chunkBricks);

/// Metadata keys on every grid (OpenVDB grid metadata) besides the grid class and name.
namespace key {
constexpr const char* LEVEL = "volcast_level";
constexpr const char* BRICK = "volcast_brick";  ///< Vec3i brick index
constexpr const char* UNITS = "volcast_units";
constexpr const char* VALUE_MIN = "volcast_min";
constexpr const char* VALUE_MAX = "volcast_max";
}  // namespace key

}  // namespace volcast::store
