#pragma once
/// @file StoreReader.h
/// Reads a brick store: the manifest and brick summaries up front (small), then any brick of
/// any level and channel on demand. A brick's chunk file is read whole, checked against the
/// size and checksum in the manifest, and kept in a bounded cache of chunk files (compressed
/// bytes): the bricks a view needs lie together, so one sequential read serves its neighbours,
/// and no byte of a damaged file is ever parsed.

#include "store/Manifest.h"

#include <memory>

namespace volcast::store {

/// What a renderer needs to know of a brick before reading it.
struct BrickSummary {
    bool empty = true;  ///< every voxel is background and its gradient is zero
    float densityMin = 0, densityMax = 0;
    float gradientMagnitudeMin = 0, gradientMagnitudeMax = 0;
};

class StoreReader {
public:
    /// Opens the store folder @p folder. Throws Error(Format/Io) naming the file for a missing
    /// or corrupt manifest or summary.
    explicit StoreReader(const std::filesystem::path& folder);
    /// A store being written (StoreWriter::reader()): @p manifest holds the chunk lists and
    /// digests of what was written, @p bricks the summaries of each level's non-empty bricks.
    StoreReader(std::filesystem::path folder, StoreManifest manifest,
                const std::vector<std::vector<std::pair<Index3, BrickSummary>>>& bricks);
    ~StoreReader();
    StoreReader(const StoreReader&) = delete;
    StoreReader& operator=(const StoreReader&) = delete;

    const StoreManifest& manifest() const;
    const std::filesystem::path& folder() const;

    /// The chunk-file cache holds at most this many bytes (the most recent file is kept even
    /// when it alone is larger). Thread-safe.
    static constexpr int64_t DEFAULT_CHUNK_CACHE_BYTES = int64_t(256) << 20;
    void setChunkCacheBudget(int64_t bytes);
    int64_t chunkCacheBudget() const;

    /// Range of the brick's own voxels (no apron) of density and gradient magnitude.
    BrickSummary brickSummary(int level, const Index3& brick) const;

    /// Reads one brick of @p channel into @p out (brickExtent voxels times components, x
    /// fastest); an empty brick reads as background without touching the disk. Thread-safe.
    /// Throws Error(Format) naming the chunk file and brick when it is missing, damaged (its
    /// size or checksum differs from the manifest's) or corrupt, and Error(Usage) for a
    /// channel the store lacks.
    void readBrick(int level, Channel channel, const Index3& brick, std::vector<float>& out);

    /// A whole level as one dense x-fastest array (tests, export: small volumes only).
    std::vector<float> readLevel(int level, Channel channel);

    /// Writes @p level as one ordinary .vdb (one grid per channel, named after it) to @p path.
    /// Memory holds the whole level: meant for scans that fit in RAM.
    void exportVdb(int level, const std::filesystem::path& path);

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

}  // namespace volcast::store
