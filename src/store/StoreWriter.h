#pragma once
/// @file StoreWriter.h
/// Writes a brick store chunk by chunk: memory is one chunk's bricks at a time, whatever the
/// size of the scan, and chunks may be written from several threads at once.

#include "core/Buffer.h"
#include "store/Manifest.h"
#include "store/StoreReader.h"

#include <memory>
#include <mutex>

namespace volcast::store {

/// The voxels of one brick, x fastest, for every channel the store has. Voxels outside the
/// volume do not appear (extent is smaller at the far faces).
struct BrickBuffers {
    Index3 brick{};
    Index3 extent{};
    FloatBuffer density;            ///< extent voxels
    FloatBuffer gradientMagnitude;  ///< extent voxels
    FloatBuffer gradient;           ///< 3 per voxel, empty unless the store has it
};

/// Whether a StoreWriter makes its folder or writes into one that another process of the same
/// conversion made.
enum class StoreFolder { Create, Join };

class StoreWriter {
public:
    /// Creates @p folder (which must not exist) for a store whose manifest so far has the
    /// layout (brickSize, chunkBricks, channels, background, geometry, levels with layouts);
    /// with StoreFolder::Join, the folder and its level folders must exist.
    StoreWriter(std::filesystem::path folder, const StoreManifest& layout,
                StoreFolder mode = StoreFolder::Create);
    ~StoreWriter();
    StoreWriter(const StoreWriter&) = delete;
    StoreWriter& operator=(const StoreWriter&) = delete;

    /// Writes chunk @p chunk of @p level from its bricks (all bricks of the chunk, any order).
    /// Empty bricks (every voxel background, zero gradient) are not stored; a chunk of empty
    /// bricks writes no file. Thread-safe for distinct chunks. Throws Error(Io) naming the file.
    void writeChunk(int level, const Index3& chunk, const std::vector<BrickBuffers>& bricks);

    /// Writes summary.vdb and manifest.json, filling @p manifest's per-level statistics and
    /// chunk lists. Call once, after every chunk.
    void finish(StoreManifest& manifest);

    /// A conversion split across processes: each writes its own chunks, then sends what it
    /// recorded of a level (exportLevel) to the others, which add it (importLevel). Importing
    /// the exports of every other writer completes the level here, as if this writer had
    /// written all of its chunks; the figures are sums, ranges and sets, so order is immaterial.
    std::string exportLevel(int level) const;
    /// Throws Error(Format) for bytes that are not an export of this store's layout.
    void importLevel(int level, const std::string& bytes);
    /// A reader of the chunks recorded so far (levels still being written read as empty).
    std::unique_ptr<StoreReader> reader() const;

    int64_t bytesWritten() const;
    /// CPU seconds of the threads in writeChunk()'s file writing: the serialisation and
    /// compression of the grids and the kernel's writes (making the leaves, the brick
    /// statistics and everything before are not in it).
    double fileWriteCpuSeconds() const;

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

}  // namespace volcast::store
