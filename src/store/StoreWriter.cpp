#include "store/StoreWriter.h"

#include "core/Error.h"
#include "store/BrickStats.h"
#include "store/LeafFile.h"
#include "store/MagnitudeHistogram.h"
#include "store/VdbFile.h"
#include "store/VdbUtil.h"

#include <time.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <optional>
#include <type_traits>

namespace fs = std::filesystem;

namespace volcast::store {
namespace {

using openvdb::Coord;
using openvdb::FloatGrid;
using openvdb::Vec3SGrid;

struct Range {
    float min = std::numeric_limits<float>::infinity();
    float max = -std::numeric_limits<float>::infinity();
    void add(float v) {
        min = std::min(min, v);
        max = std::max(max, v);
    }
};

/// The 8^3 leaves of a dense x-fastest brick that hold an active voxel (leaves of inactive
/// voxels only are never made, so empty space costs nothing); a voxel is active when
/// @p isActive says so, and inactive voxels hold @p background. Returns the active voxel count.
template <typename GridT, typename ValueAt, typename IsActive>
int64_t fillLeaves(std::vector<typename GridT::TreeType::LeafNodeType>& leaves, const Coord& origin,
                   const Index3& extent, const typename GridT::ValueType& background,
                   const ValueAt& valueAt, const IsActive& isActive) {
    using LeafT = typename GridT::TreeType::LeafNodeType;
    constexpr int L = int(LeafT::DIM);
    int64_t active = 0;
    const int nx = int(extent[0]), ny = int(extent[1]);
    leaves.reserve(
        size_t((extent[0] + L - 1) / L * ((extent[1] + L - 1) / L) * ((extent[2] + L - 1) / L)));
    // x outermost: the order in which a tree visits leaves, which the file writer keeps.
    for (int lx = 0; lx < extent[0]; lx += L)
        for (int ly = 0; ly < extent[1]; ly += L)
            for (int lz = 0; lz < extent[2]; lz += L) {
                const int ex = std::min<int>(L, nx - lx);
                const int ey = std::min<int>(L, ny - ly);
                const int ez = std::min<int>(L, int(extent[2]) - lz);
                // Source rows are contiguous in x; the leaf's offset is x * 64 + y * 8 + z.
                bool any = false;
                for (int z = 0; z < ez && !any; ++z)
                    for (int y = 0; y < ey && !any; ++y) {
                        const size_t row = size_t(lx) + size_t(nx) * size_t(ly + y + ny * (lz + z));
                        for (int x = 0; x < ex; ++x) any |= isActive(row + size_t(x));
                    }
                if (!any) continue;
                LeafT& leaf = leaves.emplace_back(origin.offsetBy(lx, ly, lz), background);
                auto* data = leaf.buffer().data();
                auto& mask = leaf.getValueMask();
                for (int z = 0; z < ez; ++z)
                    for (int y = 0; y < ey; ++y) {
                        const size_t row = size_t(lx) + size_t(nx) * size_t(ly + y + ny * (lz + z));
                        for (int x = 0; x < ex; ++x) {
                            if (!isActive(row + size_t(x))) continue;
                            const openvdb::Index offset = openvdb::Index(
                                (x << (2 * LeafT::LOG2DIM)) + (y << LeafT::LOG2DIM) + z);
                            data[offset] = valueAt(row + size_t(x));
                            mask.setOn(offset);
                            ++active;
                        }
                    }
            }
    return active;
}

void tagGrid(openvdb::GridBase& grid, Channel c, int level, const Index3& brick,
             const std::string& units, const Range& r) {
    grid.setName(brickGridName(c, brick));
    grid.setGridClass(openvdb::GRID_UNKNOWN);
    grid.insertMeta(key::LEVEL, openvdb::Int32Metadata(level));
    grid.insertMeta(key::BRICK, openvdb::Vec3IMetadata(
                                    openvdb::Vec3i(int(brick[0]), int(brick[1]), int(brick[2]))));
    grid.insertMeta(key::UNITS, openvdb::StringMetadata(units));
    grid.insertMeta(key::VALUE_MIN, openvdb::FloatMetadata(r.min));
    grid.insertMeta(key::VALUE_MAX, openvdb::FloatMetadata(r.max));
}

/// The per-brick and per-chunk figures writeChunk() hands to its level.
struct ChunkTally {
    struct Brick {
        Index3 brick;
        Range density, gmag;
    };
    std::vector<Brick> bricks;  ///< the non-empty ones
    int64_t active = 0;
    Range gmag;
    MagnitudeHistogram gmags;
};

/// Each chunk is self-describing for other tools (vdb_print -m shows this).
openvdb::MetaMap chunkMetadata(const StoreManifest& m, int level, const Index3& chunk) {
    openvdb::MetaMap meta;
    meta.insertMeta("volcast_format", openvdb::StringMetadata(FORMAT_NAME));
    meta.insertMeta("volcast_format_version", openvdb::Int32Metadata(m.formatVersion));
    meta.insertMeta("volcast_source", openvdb::StringMetadata(m.source));
    meta.insertMeta("volcast_modality", openvdb::StringMetadata(m.modality));
    meta.insertMeta(key::UNITS, openvdb::StringMetadata(m.units));
    meta.insertMeta("volcast_gradient_estimator", openvdb::StringMetadata(m.gradientEstimator));
    meta.insertMeta("volcast_background",
                    openvdb::StringMetadata(m.background ? str(*m.background) : "none"));
    meta.insertMeta(key::LEVEL, openvdb::Int32Metadata(level));
    meta.insertMeta("volcast_chunk", openvdb::Vec3IMetadata(openvdb::Vec3i(
                                         int(chunk[0]), int(chunk[1]), int(chunk[2]))));
    return meta;
}

uint32_t compressionFlags(const StoreManifest& m) {
    uint32_t compression = openvdb::io::COMPRESS_ACTIVE_MASK;
    if (m.compression == "blosc" && openvdb::io::Archive::hasBloscCompression())
        compression |= openvdb::io::COMPRESS_BLOSC;
    else if (m.compression != "none")
        compression |= openvdb::io::COMPRESS_ZIP;
    return compression;
}

/// Runs @p body, adding the CPU time this thread spent in it to @p nanos.
template <typename F>
void timed(int64_t& nanos, F&& body) {
    auto now = [] {
        timespec t{};
        clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
        return int64_t(t.tv_sec) * 1000000000 + t.tv_nsec;
    };
    const int64_t t0 = now();
    body();
    nanos += now() - t0;
}

/// The grids of one brick, added to a chunk file as they are made, so that a chunk's leaves
/// never all live at once.
class BrickGrids {
public:
    BrickGrids(const StoreManifest& m, int level, vdb::LeafFileWriter& file)
        : mManifest(m),
          mLevel(level),
          mFile(file),
          mTransform(vdb::levelTransform(m.levels[size_t(level)].indexToWorld)) {}

    /// Adds the grids of brick @p b, whose statistics are @p s; returns its active density
    /// voxels.
    int64_t add(const BrickBuffers& b, const ChunkTally::Brick& s) {
        const StoreManifest& m = mManifest;
        const bool dense = !m.background.has_value();
        const float background = float(m.background.value_or(0.0));
        const Coord origin = vdb::brickOrigin(b.brick, m.brickSize);
        vdb::LeafGrid<FloatGrid> density{shell<FloatGrid>(b, Channel::Density, s.density), {}};
        const int64_t active = fillLeaves<FloatGrid>(
            density.leaves, origin, b.extent, background, [&](size_t i) { return b.density[i]; },
            [&](size_t i) { return dense || b.density[i] != background; });
        addGrid(density);
        if (m.storesChannel(Channel::GradientMagnitude)) {
            vdb::LeafGrid<FloatGrid> gmag{shell<FloatGrid>(b, Channel::GradientMagnitude, s.gmag),
                                          {}};
            fillLeaves<FloatGrid>(
                gmag.leaves, origin, b.extent, 0.0f,
                [&](size_t i) { return b.gradientMagnitude[i]; },
                [&](size_t i) { return b.gradientMagnitude[i] != 0.0f; });
            addGrid(gmag);
        }
        if (m.storesChannel(Channel::Gradient)) {
            vdb::LeafGrid<Vec3SGrid> grad{shell<Vec3SGrid>(b, Channel::Gradient, s.gmag), {}};
            grad.shell->setVectorType(openvdb::VEC_COVARIANT);  // a gradient transforms so
            const float* g = b.gradient.data();
            fillLeaves<Vec3SGrid>(
                grad.leaves, origin, b.extent, openvdb::Vec3s(0.0f),
                [&](size_t i) { return openvdb::Vec3s(g[3 * i], g[3 * i + 1], g[3 * i + 2]); },
                [&](size_t i) {
                    return g[3 * i] != 0.0f || g[3 * i + 1] != 0.0f || g[3 * i + 2] != 0.0f;
                });
            addGrid(grad);
        }
        return active;
    }
    /// CPU time spent serialising and compressing grids.
    int64_t writeNanos() const { return mWriteNanos; }

private:
    template <typename GridT>
    typename GridT::Ptr shell(const BrickBuffers& b, Channel c, const Range& r) const {
        const bool density = c == Channel::Density;
        auto grid = GridT::create(
            typename GridT::ValueType(density ? float(mManifest.background.value_or(0.0)) : 0.0f));
        grid->setTransform(mTransform);
        tagGrid(*grid, c, mLevel, b.brick,
                density ? mManifest.units : channelUnits(c, mManifest.units), r);
        return grid;
    }
    template <typename GridT>
    void addGrid(vdb::LeafGrid<GridT>& g) {
        timed(mWriteNanos, [&] { mFile.add(g); });
    }

    const StoreManifest& mManifest;
    int mLevel;
    vdb::LeafFileWriter& mFile;
    openvdb::math::Transform::Ptr mTransform;
    int64_t mWriteNanos = 0;
};

/// Brick @p b's statistics; nullopt when it is empty (every voxel background and a zero
/// gradient), which its absence from the summary says.
std::optional<ChunkTally::Brick> brickSummary(const BrickBuffers& b, const StoreManifest& m,
                                              bool withGradient) {
    const size_t n = size_t(b.extent[0] * b.extent[1] * b.extent[2]);
    CHECK_EQ(b.density.size(), n);
    CHECK_EQ(b.gradientMagnitude.size(), n);
    if (withGradient) CHECK_EQ(b.gradient.size(), 3 * n);
    const float background = float(m.background.value_or(0.0));
    const BrickStats st =
        computeBrickStats(b.density.data(), b.gradientMagnitude.data(), n, background);
    const bool anyDensity = !m.background.has_value() || st.anyDensityNotBackground;
    if (!anyDensity && !st.anyGradientNonZero) return std::nullopt;
    return ChunkTally::Brick{b.brick,
                             {st.densityMin, st.densityMax},
                             {st.gradientMagnitudeMin, st.gradientMagnitudeMax}};
}

/// Plain values appended to (and read back from) a byte string, for exportLevel().
class Bytes {
public:
    explicit Bytes(std::string data = {}) : mData(std::move(data)) {}
    template <typename T>
    void put(const T& v) {
        static_assert(std::is_trivially_copyable_v<T>);
        mData.append(reinterpret_cast<const char*>(&v), sizeof v);
    }
    template <typename T>
    T get() {
        if (mData.size() - mPos < sizeof(T))
            fail(ErrorCategory::Format, "a level export ends after ", mPos, " bytes");
        T v;
        std::memcpy(&v, mData.data() + mPos, sizeof v);
        mPos += sizeof v;
        return v;
    }
    bool atEnd() const { return mPos == mData.size(); }
    const std::string& data() const { return mData; }

private:
    std::string mData;
    size_t mPos = 0;
};

constexpr uint64_t EXPORT_TAG = 0x766f6c636173744cull;  // "volcastL"

}  // namespace

struct StoreWriter::Impl {
    fs::path folder;
    StoreManifest layout;
    std::atomic<int64_t> bytesWritten{0};
    std::atomic<int64_t> fileWriteCpuNanos{0};
    struct LevelState {
        std::mutex mutex;
        // Brick-resolution summaries: min/max of density and gradient magnitude.
        FloatGrid::Ptr summary[4];
        int64_t activeVoxels = 0;
        int64_t nonEmptyBricks = 0;
        std::vector<std::pair<Index3, FileDigest>> chunkFiles;
        Range gradientMagnitude;
        MagnitudeHistogram gradientMagnitudes;  ///< of the voxels that are not background
    };
    std::vector<std::unique_ptr<LevelState>> levels;

    /// Adds a written chunk's figures to its level; @p digest is null when it has no file.
    void record(int level, const Index3& chunk, const ChunkTally& tally, const FileDigest* digest);
    /// Fills @p info's statistics and chunk list, and @p files' digests of its chunks, from
    /// what level @p level recorded.
    void describe(int level, LevelInfo& info, std::map<std::string, FileDigest>& files) const;
};

StoreWriter::StoreWriter(fs::path folder, const StoreManifest& layout, StoreFolder mode)
    : mImpl(std::make_unique<Impl>()) {
    vdb::initOnce();
    mImpl->folder = std::move(folder);
    mImpl->layout = layout;
    std::error_code ec;
    if (mode == StoreFolder::Join) {
        if (!fs::is_directory(mImpl->folder, ec))
            fail(ErrorCategory::Io, mImpl->folder.string(),
                 ": the store folder another process made is not there (the output folder must "
                 "be on a file system every process shares)");
    } else if (!fs::create_directory(mImpl->folder, ec) || ec) {
        fail(ErrorCategory::Io, mImpl->folder.string(), ": cannot create the store folder",
             ec ? " (" + ec.message() + ")" : std::string(" (it exists)"));
    }
    for (const LevelInfo& l : layout.levels) {
        if (mode == StoreFolder::Create)
            fs::create_directory(mImpl->folder / str("L", l.layout.level), ec);
        if (ec)
            fail(ErrorCategory::Io, (mImpl->folder / str("L", l.layout.level)).string(),
                 ": cannot create (", ec.message(), ")");
        auto state = std::make_unique<Impl::LevelState>();
        for (auto& g : state->summary) g = FloatGrid::create(0.0f);
        mImpl->levels.push_back(std::move(state));
    }
}

StoreWriter::~StoreWriter() = default;

int64_t StoreWriter::bytesWritten() const {
    return mImpl->bytesWritten;
}

double StoreWriter::fileWriteCpuSeconds() const {
    return double(mImpl->fileWriteCpuNanos) * 1e-9;
}

void StoreWriter::writeChunk(int level, const Index3& chunk,
                             const std::vector<BrickBuffers>& bricks) {
    const StoreManifest& m = mImpl->layout;
    CHECK_LT(size_t(level), m.levels.size());
    const bool dense = !m.background.has_value();
    const float background = float(m.background.value_or(0.0));
    ChunkTally tally;
    std::optional<vdb::LeafFileWriter> file;
    std::optional<BrickGrids> grids;
    for (const BrickBuffers& b : bricks) {
        const auto s = brickSummary(b, m, m.storesChannel(Channel::Gradient));
        if (!s) continue;
        for (size_t i = 0; i < b.density.size(); ++i)
            if (dense || b.density[i] != background) tally.gmags.add(b.gradientMagnitude[i]);
        if (!file) {
            file.emplace(chunkMetadata(m, level, chunk), compressionFlags(m));
            grids.emplace(m, level, *file);
        }
        tally.active += grids->add(b, *s);
        tally.gmag.add(s->gmag.min);
        tally.gmag.add(s->gmag.max);
        tally.bricks.push_back(*s);
    }
    FileDigest digest;
    if (file) {
        int64_t nanos = grids->writeNanos();
        timed(nanos, [&] { digest = file->write(mImpl->folder / chunkPath(level, chunk)); });
        mImpl->bytesWritten += digest.bytes;
        mImpl->fileWriteCpuNanos += nanos;
    }
    mImpl->record(level, chunk, tally, file ? &digest : nullptr);
}

void StoreWriter::Impl::record(int level, const Index3& chunk, const ChunkTally& tally,
                               const FileDigest* digest) {
    LevelState& state = *levels[size_t(level)];
    std::lock_guard<std::mutex> lock(state.mutex);
    for (const ChunkTally::Brick& s : tally.bricks) {
        const Coord c{int(s.brick[0]), int(s.brick[1]), int(s.brick[2])};
        state.summary[0]->tree().setValueOn(c, s.density.min);
        state.summary[1]->tree().setValueOn(c, s.density.max);
        state.summary[2]->tree().setValueOn(c, s.gmag.min);
        state.summary[3]->tree().setValueOn(c, s.gmag.max);
    }
    state.activeVoxels += tally.active;
    state.nonEmptyBricks += int64_t(tally.bricks.size());
    if (digest) state.chunkFiles.emplace_back(chunk, *digest);
    if (!tally.bricks.empty()) {
        state.gradientMagnitude.add(tally.gmag.min);
        state.gradientMagnitude.add(tally.gmag.max);
        state.gradientMagnitudes.merge(tally.gmags);
    }
}

void StoreWriter::Impl::describe(int level, LevelInfo& info,
                                 std::map<std::string, FileDigest>& files) const {
    const LevelState& state = *levels[size_t(level)];
    info.activeVoxels = state.activeVoxels;
    info.nonEmptyBricks = state.nonEmptyBricks;
    auto chunks = state.chunkFiles;
    std::sort(chunks.begin(), chunks.end(),
              [](const auto& a, const auto& b) { return a.first < b.first; });
    info.chunkFiles.clear();
    for (const auto& [chunk, digest] : chunks) {
        info.chunkFiles.push_back(chunk);
        files[chunkPath(level, chunk)] = digest;
    }
    info.gradientMagnitudeRange =
        state.nonEmptyBricks
            ? std::array<double, 2>{state.gradientMagnitude.min, state.gradientMagnitude.max}
            : std::array<double, 2>{0, 0};
    info.gradientMagnitudePercentiles = state.gradientMagnitudes.percentiles();
}

std::string StoreWriter::exportLevel(int level) const {
    CHECK_LT(size_t(level), mImpl->levels.size());
    Impl::LevelState& state = *mImpl->levels[size_t(level)];
    std::lock_guard<std::mutex> lock(state.mutex);
    Bytes out;
    out.put(EXPORT_TAG);
    out.put(int32_t(level));
    out.put(state.activeVoxels);
    out.put(state.nonEmptyBricks);
    out.put(state.gradientMagnitude);
    out.put(state.gradientMagnitudes.counts());
    out.put(uint64_t(state.chunkFiles.size()));
    for (const auto& [chunk, digest] : state.chunkFiles) {
        out.put(chunk);
        out.put(digest);
    }
    out.put(uint64_t(state.summary[0]->activeVoxelCount()));
    for (auto it = state.summary[0]->cbeginValueOn(); it; ++it) {
        const Coord c = it.getCoord();
        out.put(c);
        for (const auto& g : state.summary) out.put(g->tree().getValue(c));
    }
    return out.data();
}

void StoreWriter::importLevel(int level, const std::string& bytes) {
    CHECK_LT(size_t(level), mImpl->levels.size());
    Bytes in(bytes);
    if (in.get<uint64_t>() != EXPORT_TAG || in.get<int32_t>() != level)
        fail(ErrorCategory::Format, "a level export is not one of level ", level);
    Impl::LevelState& state = *mImpl->levels[size_t(level)];
    std::lock_guard<std::mutex> lock(state.mutex);
    state.activeVoxels += in.get<int64_t>();
    state.nonEmptyBricks += in.get<int64_t>();
    const Range r = in.get<Range>();  // empty (+inf, -inf) where the writer had no brick
    state.gradientMagnitude.min = std::min(state.gradientMagnitude.min, r.min);
    state.gradientMagnitude.max = std::max(state.gradientMagnitude.max, r.max);
    const auto counts = in.get<std::array<int64_t, MagnitudeHistogram::BINS>>();
    for (size_t i = 0; i < counts.size(); ++i) state.gradientMagnitudes.counts()[i] += counts[i];
    const Index3 chunks = mImpl->layout.levels[size_t(level)].layout.chunks;
    for (uint64_t n = in.get<uint64_t>(); n > 0; --n) {
        const Index3 chunk = in.get<Index3>();
        for (int a = 0; a < 3; ++a)
            if (chunk[a] < 0 || chunk[a] >= chunks[a])
                fail(ErrorCategory::Format, "a level export names chunk ", chunk[0], ",", chunk[1],
                     ",", chunk[2], " outside level ", level);
        state.chunkFiles.emplace_back(chunk, in.get<FileDigest>());
    }
    for (uint64_t n = in.get<uint64_t>(); n > 0; --n) {
        const Coord c = in.get<Coord>();
        for (const auto& g : state.summary) g->tree().setValueOn(c, in.get<float>());
    }
    if (!in.atEnd()) fail(ErrorCategory::Format, "a level export of level ", level, " is too long");
}

std::unique_ptr<StoreReader> StoreWriter::reader() const {
    StoreManifest m = mImpl->layout;
    std::vector<std::vector<std::pair<Index3, BrickSummary>>> bricks(m.levels.size());
    for (size_t l = 0; l < m.levels.size(); ++l) {
        Impl::LevelState& state = *mImpl->levels[l];
        std::lock_guard<std::mutex> lock(state.mutex);
        mImpl->describe(int(l), m.levels[l], m.files);
        for (auto it = state.summary[0]->cbeginValueOn(); it; ++it) {
            const Coord c = it.getCoord();
            BrickSummary s;
            s.empty = false;
            s.densityMin = *it;
            s.densityMax = state.summary[1]->tree().getValue(c);
            s.gradientMagnitudeMin = state.summary[2]->tree().getValue(c);
            s.gradientMagnitudeMax = state.summary[3]->tree().getValue(c);
            bricks[l].emplace_back(Index3{c[0], c[1], c[2]}, s);
        }
    }
    return std::make_unique<StoreReader>(mImpl->folder, std::move(m), bricks);
}

void StoreWriter::finish(StoreManifest& manifest) {
    openvdb::GridPtrVec grids;
    for (size_t l = 0; l < mImpl->levels.size(); ++l) {
        Impl::LevelState& state = *mImpl->levels[l];
        LevelInfo& info = manifest.levels[l];
        mImpl->describe(int(l), info, manifest.files);
        // Brick b of the summary sits at the world position of the brick's first voxel.
        auto transform = vdb::levelTransform(info.indexToWorld);
        transform->preScale(double(manifest.brickSize));
        const Channel channels[4] = {Channel::Density, Channel::Density, Channel::GradientMagnitude,
                                     Channel::GradientMagnitude};
        for (int g = 0; g < 4; ++g) {
            state.summary[g]->setName(summaryGridName(int(l), channels[g], g % 2 == 1));
            state.summary[g]->setTransform(transform->copy());
            state.summary[g]->insertMeta(key::LEVEL, openvdb::Int32Metadata(int(l)));
            grids.push_back(state.summary[g]);
        }
    }
    const fs::path summaryPath = mImpl->folder / SUMMARY_FILE;
    const FileDigest summary =
        vdb::writeFile(summaryPath, grids, openvdb::MetaMap(),
                       openvdb::io::COMPRESS_ZIP | openvdb::io::COMPRESS_ACTIVE_MASK);
    manifest.files[SUMMARY_FILE] = summary;
    mImpl->bytesWritten += summary.bytes;
    if (manifest.formatVersion < 2) manifest.files.clear();  // format 1 had no checksums
    writeManifest(manifest, mImpl->folder / MANIFEST_FILE);
    std::error_code ec;
    mImpl->bytesWritten += int64_t(fs::file_size(mImpl->folder / MANIFEST_FILE, ec));
}

}  // namespace volcast::store
