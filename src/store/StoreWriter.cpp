#include "store/StoreWriter.h"

#include "core/Error.h"
#include "store/BrickStats.h"
#include "store/MagnitudeHistogram.h"
#include "store/VdbFile.h"
#include "store/VdbUtil.h"

#include <tbb/task_arena.h>

#include <time.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>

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

/// Fills @p tree from a dense x-fastest brick, one 8^3 leaf at a time: leaves holding only
/// inactive voxels are never allocated (so empty space costs nothing), and a voxel is active
/// when @p isActive says so. Returns the active voxel count.
template <typename TreeT, typename ValueAt, typename IsActive>
int64_t fillBrick(TreeT& tree, const Coord& origin, const Index3& extent, const ValueAt& valueAt,
                  const IsActive& isActive) {
    using LeafT = typename TreeT::LeafNodeType;
    constexpr int L = int(LeafT::DIM);
    int64_t active = 0;
    openvdb::tree::ValueAccessor<TreeT> acc(tree);
    const int nx = int(extent[0]), ny = int(extent[1]);
    for (int lz = 0; lz < extent[2]; lz += L)
        for (int ly = 0; ly < extent[1]; ly += L)
            for (int lx = 0; lx < extent[0]; lx += L) {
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
                if (!any) continue;  // leaves of background only are never allocated
                LeafT* leaf = acc.touchLeaf(origin.offsetBy(lx, ly, lz));
                // Straight into the leaf's buffer and mask: setValueOn() per voxel re-checks
                // the buffer's (delayed-loading) state every time.
                auto* data = leaf->buffer().data();
                auto& mask = leaf->getValueMask();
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
};

StoreWriter::StoreWriter(fs::path folder, const StoreManifest& layout)
    : mImpl(std::make_unique<Impl>()) {
    vdb::initOnce();
    mImpl->folder = std::move(folder);
    mImpl->layout = layout;
    std::error_code ec;
    if (!fs::create_directory(mImpl->folder, ec) || ec)
        fail(ErrorCategory::Io, mImpl->folder.string(), ": cannot create the store folder",
             ec ? " (" + ec.message() + ")" : std::string(" (it exists)"));
    for (const LevelInfo& l : layout.levels) {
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
    auto transform = vdb::levelTransform(m.levels[size_t(level)].indexToWorld);
    const bool dense = !m.background.has_value();
    const float background = float(m.background.value_or(0.0));
    const bool withGradient = m.storesChannel(Channel::Gradient);
    const bool withMagnitude = m.storesChannel(Channel::GradientMagnitude);

    openvdb::GridPtrVec grids;
    struct Summary {
        Index3 brick;
        Range density, gmag;
    };
    std::vector<Summary> summaries;
    int64_t active = 0;
    Range chunkGmag;
    MagnitudeHistogram chunkGmags;
    for (const BrickBuffers& b : bricks) {
        const size_t n = size_t(b.extent[0] * b.extent[1] * b.extent[2]);
        CHECK_EQ(b.density.size(), n);
        CHECK_EQ(b.gradientMagnitude.size(), n);
        if (withGradient) CHECK_EQ(b.gradient.size(), 3 * n);
        Summary s{b.brick, {}, {}};
        bool anyDensity = dense, anyGmag = false;
        const BrickStats st =
            computeBrickStats(b.density.data(), b.gradientMagnitude.data(), n, background);
        s.density = {st.densityMin, st.densityMax};
        s.gmag = {st.gradientMagnitudeMin, st.gradientMagnitudeMax};
        anyDensity = anyDensity || st.anyDensityNotBackground;
        anyGmag = st.anyGradientNonZero;
        if (!anyDensity && !anyGmag) continue;  // empty: the summary's absence says so
        for (size_t i = 0; i < n; ++i)
            if (dense || b.density[i] != background) chunkGmags.add(b.gradientMagnitude[i]);
        const Coord origin = vdb::brickOrigin(b.brick, m.brickSize);

        auto density = FloatGrid::create(background);
        active += fillBrick(
            density->tree(), origin, b.extent, [&](size_t i) { return b.density[i]; },
            [&](size_t i) { return dense || b.density[i] != background; });
        density->setTransform(transform);
        tagGrid(*density, Channel::Density, level, b.brick, m.units, s.density);
        grids.push_back(density);

        if (withMagnitude) {
            auto gmag = FloatGrid::create(0.0f);
            fillBrick(
                gmag->tree(), origin, b.extent, [&](size_t i) { return b.gradientMagnitude[i]; },
                [&](size_t i) { return b.gradientMagnitude[i] != 0.0f; });
            gmag->setTransform(transform);
            tagGrid(*gmag, Channel::GradientMagnitude, level, b.brick,
                    channelUnits(Channel::GradientMagnitude, m.units), s.gmag);
            grids.push_back(gmag);
        }

        if (withGradient) {
            auto grad = Vec3SGrid::create(openvdb::Vec3s(0.0f));
            const float* g = b.gradient.data();
            fillBrick(
                grad->tree(), origin, b.extent,
                [&](size_t i) { return openvdb::Vec3s(g[3 * i], g[3 * i + 1], g[3 * i + 2]); },
                [&](size_t i) {
                    return g[3 * i] != 0.0f || g[3 * i + 1] != 0.0f || g[3 * i + 2] != 0.0f;
                });
            grad->setTransform(transform);
            grad->setVectorType(openvdb::VEC_COVARIANT);  // a gradient transforms covariantly
            tagGrid(*grad, Channel::Gradient, level, b.brick,
                    channelUnits(Channel::Gradient, m.units), s.gmag);
            grids.push_back(grad);
        }
        chunkGmag.add(s.gmag.min);
        chunkGmag.add(s.gmag.max);
        summaries.push_back(s);
    }

    FileDigest digest;
    if (!grids.empty()) {
        const fs::path path = mImpl->folder / chunkPath(level, chunk);
        uint32_t compression = openvdb::io::COMPRESS_ACTIVE_MASK;
        if (m.compression == "blosc" && openvdb::io::Archive::hasBloscCompression())
            compression |= openvdb::io::COMPRESS_BLOSC;
        else if (m.compression != "none")
            compression |= openvdb::io::COMPRESS_ZIP;
        // Each chunk is self-describing for other tools (vdb_print -m shows this).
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
        // This thread's CPU time; isolated, so that while OpenVDB's parallel loops inside the
        // write wait, the thread runs none of the other chunks' work.
        auto threadNanos = [] {
            timespec t{};
            clock_gettime(CLOCK_THREAD_CPUTIME_ID, &t);
            return int64_t(t.tv_sec) * 1000000000 + t.tv_nsec;
        };
        const int64_t t0 = threadNanos();
        tbb::this_task_arena::isolate(
            [&] { digest = vdb::writeFile(path, grids, meta, compression); });
        mImpl->bytesWritten += digest.bytes;
        mImpl->fileWriteCpuNanos += threadNanos() - t0;
    }

    Impl::LevelState& state = *mImpl->levels[size_t(level)];
    std::lock_guard<std::mutex> lock(state.mutex);
    for (const Summary& s : summaries) {
        const Coord c{int(s.brick[0]), int(s.brick[1]), int(s.brick[2])};
        state.summary[0]->tree().setValueOn(c, s.density.min);
        state.summary[1]->tree().setValueOn(c, s.density.max);
        state.summary[2]->tree().setValueOn(c, s.gmag.min);
        state.summary[3]->tree().setValueOn(c, s.gmag.max);
    }
    state.activeVoxels += active;
    state.nonEmptyBricks += int64_t(summaries.size());
    if (!grids.empty()) state.chunkFiles.emplace_back(chunk, digest);
    if (!summaries.empty()) {
        state.gradientMagnitude.add(chunkGmag.min);
        state.gradientMagnitude.add(chunkGmag.max);
        state.gradientMagnitudes.merge(chunkGmags);
    }
}

void StoreWriter::finish(StoreManifest& manifest) {
    openvdb::GridPtrVec grids;
    for (size_t l = 0; l < mImpl->levels.size(); ++l) {
        Impl::LevelState& state = *mImpl->levels[l];
        LevelInfo& info = manifest.levels[l];
        info.activeVoxels = state.activeVoxels;
        info.nonEmptyBricks = state.nonEmptyBricks;
        std::sort(state.chunkFiles.begin(), state.chunkFiles.end(),
                  [](const auto& a, const auto& b) { return a.first < b.first; });
        info.chunkFiles.clear();
        for (const auto& [chunk, digest] : state.chunkFiles) {
            info.chunkFiles.push_back(chunk);
            manifest.files[chunkPath(int(l), chunk)] = digest;
        }
        info.gradientMagnitudeRange =
            state.nonEmptyBricks
                ? std::array<double, 2>{state.gradientMagnitude.min, state.gradientMagnitude.max}
                : std::array<double, 2>{0, 0};
        info.gradientMagnitudePercentiles = state.gradientMagnitudes.percentiles();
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
