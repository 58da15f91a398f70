#include "store/StoreReader.h"

#include "classify/Gradient.h"
#include "core/Error.h"
#include "store/VdbUtil.h"

#include <openvdb/io/File.h>
#include <openvdb/tools/Dense.h>

#include <deque>
#include <map>

namespace fs = std::filesystem;

namespace volcast::store {
namespace {

using openvdb::Coord;
using openvdb::CoordBBox;
using openvdb::FloatGrid;
using openvdb::Vec3SGrid;

/// An open chunk file; OpenVDB's io::File shares one stream, so reads of one file serialise.
struct OpenChunk {
    std::mutex mutex;
    std::unique_ptr<openvdb::io::File> file;
};

CoordBBox brickBox(const Index3& brick, const Index3& extent, int brickSize) {
    const Coord lo = vdb::brickOrigin(brick, brickSize);
    return CoordBBox(lo, lo.offsetBy(int(extent[0]) - 1, int(extent[1]) - 1, int(extent[2]) - 1));
}

}  // namespace

struct StoreReader::Impl {
    fs::path folder;
    StoreManifest manifest;
    // Per level: density min, density max, gradient magnitude min, max (brick resolution).
    std::vector<std::array<FloatGrid::Ptr, 4>> summaries;

    std::mutex cacheMutex;
    std::map<std::pair<int, Index3>, std::shared_ptr<OpenChunk>> openChunks;
    std::deque<std::pair<int, Index3>> openOrder;  // oldest first, for closing
    static constexpr size_t MAX_OPEN_CHUNKS = 64;

    std::shared_ptr<OpenChunk> chunk(int level, const Index3& chunk, const Index3& brick);
    /// Reads the stored grid of @p channel of @p brick (extent voxels) into @p out.
    void readStored(int level, Channel channel, const Index3& brick, const Index3& extent,
                    std::vector<float>& out);
};

std::shared_ptr<OpenChunk> StoreReader::Impl::chunk(int level, const Index3& c,
                                                    const Index3& brick) {
    std::lock_guard<std::mutex> lock(cacheMutex);
    const auto key = std::make_pair(level, c);
    if (auto it = openChunks.find(key); it != openChunks.end()) return it->second;
    const fs::path path = folder / chunkPath(level, c);
    auto open = std::make_shared<OpenChunk>();
    try {
        open->file = std::make_unique<openvdb::io::File>(path.string());
        open->file->open(/*delayLoad=*/false);  // never rely on delayed loading
    } catch (const std::exception& e) {
        fail(ErrorCategory::Format, path.string(), ": cannot open chunk holding brick ", brick[0],
             ",", brick[1], ",", brick[2], " of level ", level, " (", e.what(), ")");
    }
    if (openOrder.size() >= MAX_OPEN_CHUNKS) {
        openChunks.erase(openOrder.front());  // readers still holding it keep it alive
        openOrder.pop_front();
    }
    openChunks[key] = open;
    openOrder.push_back(key);
    return open;
}

StoreReader::StoreReader(const fs::path& folder) : mImpl(std::make_unique<Impl>()) {
    vdb::initOnce();
    mImpl->folder = folder;
    if (!fs::is_directory(folder))
        fail(ErrorCategory::Io, folder.string(), ": not a volcast store (no such folder)");
    mImpl->manifest = readManifest(folder / MANIFEST_FILE);
    const fs::path summaryPath = folder / SUMMARY_FILE;
    try {
        openvdb::io::File file(summaryPath.string());
        file.open(false);
        for (size_t l = 0; l < mImpl->manifest.levels.size(); ++l) {
            std::array<FloatGrid::Ptr, 4> grids;
            const Channel channels[4] = {Channel::Density, Channel::Density,
                                         Channel::GradientMagnitude, Channel::GradientMagnitude};
            for (int g = 0; g < 4; ++g) {
                const std::string name = summaryGridName(int(l), channels[g], g % 2 == 1);
                grids[size_t(g)] = openvdb::gridPtrCast<FloatGrid>(file.readGrid(name));
                if (!grids[size_t(g)])
                    fail(ErrorCategory::Format, summaryPath.string(), ": grid ", name,
                         " is not a float grid");
            }
            mImpl->summaries.push_back(grids);
        }
    } catch (const openvdb::Exception& e) {
        fail(ErrorCategory::Format, summaryPath.string(), ": cannot read brick summaries (",
             e.what(), ")");
    }
}

StoreReader::~StoreReader() = default;

const StoreManifest& StoreReader::manifest() const {
    return mImpl->manifest;
}
const fs::path& StoreReader::folder() const {
    return mImpl->folder;
}

BrickSummary StoreReader::brickSummary(int level, const Index3& brick) const {
    CHECK_LT(size_t(level), mImpl->summaries.size());
    const auto& g = mImpl->summaries[size_t(level)];
    const Coord c{int(brick[0]), int(brick[1]), int(brick[2])};
    BrickSummary s;
    float v = 0;
    if (!g[0]->tree().probeValue(c, v)) {
        s.densityMin = s.densityMax = float(mImpl->manifest.background.value_or(0.0));
        return s;
    }
    s.empty = false;
    s.densityMin = v;
    s.densityMax = g[1]->tree().getValue(c);
    s.gradientMagnitudeMin = g[2]->tree().getValue(c);
    s.gradientMagnitudeMax = g[3]->tree().getValue(c);
    return s;
}

void StoreReader::readBrick(int level, Channel channel, const Index3& brick,
                            std::vector<float>& out) {
    const StoreManifest& m = mImpl->manifest;
    if (!m.hasChannel(channel))
        fail(ErrorCategory::Usage, mImpl->folder.string(), ": the store has no '",
             channelName(channel), "' channel (convert with it to use it)");
    CHECK_LT(size_t(level), m.levels.size());
    const LevelLayout& layout = m.levels[size_t(level)].layout;
    for (int a = 0; a < 3; ++a) CHECK(brick[a] >= 0 && brick[a] < layout.bricks[a]);
    const Index3 extent = brickExtent(layout, m.brickSize, brick);
    const size_t n = size_t(extent[0] * extent[1] * extent[2]);
    const float background = channel == Channel::Density ? float(m.background.value_or(0.0)) : 0.0f;
    out.assign(n * size_t(channelComponents(channel)), background);
    if (brickSummary(level, brick).empty) return;
    if (channel == Channel::GradientMagnitude && !m.storesChannel(channel)) {
        // Derived from the stored gradient, with the converter's own magnitude rule.
        std::vector<float> g(3 * n, 0.0f);
        mImpl->readStored(level, Channel::Gradient, brick, extent, g);
        for (size_t i = 0; i < n; ++i)
            out[i] = gradientMagnitude({g[3 * i], g[3 * i + 1], g[3 * i + 2]});
        return;
    }
    mImpl->readStored(level, channel, brick, extent, out);
}

void StoreReader::Impl::readStored(int level, Channel channel, const Index3& brick,
                                   const Index3& extent, std::vector<float>& out) {
    const Index3 c = chunkOf(brick, manifest.chunkBricks);
    auto open = chunk(level, c, brick);
    const std::string name = brickGridName(channel, brick);
    openvdb::GridBase::Ptr grid;
    {
        std::lock_guard<std::mutex> lock(open->mutex);
        try {
            grid = open->file->readGrid(name);
        } catch (const std::exception& e) {  // OpenVDB, stream and Blosc errors alike
            fail(ErrorCategory::Format, (folder / chunkPath(level, c)).string(),
                 ": cannot read brick ", brick[0], ",", brick[1], ",", brick[2], " of level ",
                 level, " (grid ", name, ": ", e.what(), ")");
        }
    }
    const CoordBBox box = brickBox(brick, extent, manifest.brickSize);
    if (channel == Channel::Gradient) {
        auto g = openvdb::gridPtrCast<Vec3SGrid>(grid);
        if (!g) fail(ErrorCategory::Format, name, ": not a Vec3f grid");
        openvdb::tools::Dense<openvdb::Vec3s, openvdb::tools::LayoutXYZ> dense(
            box, reinterpret_cast<openvdb::Vec3s*>(out.data()));
        openvdb::tools::copyToDense(*g, dense, /*serial=*/true);
    } else {
        auto g = openvdb::gridPtrCast<FloatGrid>(grid);
        if (!g) fail(ErrorCategory::Format, name, ": not a float grid");
        openvdb::tools::Dense<float, openvdb::tools::LayoutXYZ> dense(box, out.data());
        openvdb::tools::copyToDense(*g, dense, /*serial=*/true);
    }
}

std::vector<float> StoreReader::readLevel(int level, Channel channel) {
    const StoreManifest& m = mImpl->manifest;
    const LevelLayout& layout = m.levels.at(size_t(level)).layout;
    const int comps = channelComponents(channel);
    std::vector<float> all(size_t(layout.voxelCount()) * size_t(comps));
    std::vector<float> brick;
    for (int64_t bz = 0; bz < layout.bricks[2]; ++bz)
        for (int64_t by = 0; by < layout.bricks[1]; ++by)
            for (int64_t bx = 0; bx < layout.bricks[0]; ++bx) {
                const Index3 b{bx, by, bz};
                readBrick(level, channel, b, brick);
                const Index3 e = brickExtent(layout, m.brickSize, b);
                for (int64_t z = 0; z < e[2]; ++z)
                    for (int64_t y = 0; y < e[1]; ++y) {
                        const int64_t gx = bx * m.brickSize, gy = by * m.brickSize + y,
                                      gz = bz * m.brickSize + z;
                        const float* src = brick.data() + size_t((y + e[1] * z) * e[0] * comps);
                        float* dst =
                            all.data() +
                            size_t((gx + layout.dims[0] * (gy + layout.dims[1] * gz)) * comps);
                        std::copy(src, src + e[0] * comps, dst);
                    }
            }
    return all;
}

void StoreReader::exportVdb(int level, const fs::path& path) {
    const StoreManifest& m = mImpl->manifest;
    const LevelInfo& info = m.levels.at(size_t(level));
    auto transform = vdb::levelTransform(info.indexToWorld);
    openvdb::GridPtrVec grids;
    for (Channel c : m.channels) {
        openvdb::GridBase::Ptr merged;
        if (c == Channel::Gradient) {
            auto g = Vec3SGrid::create(openvdb::Vec3s(0.0f));
            g->setVectorType(openvdb::VEC_COVARIANT);
            merged = g;
        } else {
            merged =
                FloatGrid::create(c == Channel::Density ? float(m.background.value_or(0.0)) : 0.0f);
        }
        merged->setName(channelName(c));
        merged->setTransform(transform->copy());
        merged->insertMeta(key::UNITS, openvdb::StringMetadata(channelUnits(c, m.units)));
        merged->insertMeta(key::LEVEL, openvdb::Int32Metadata(level));
        for (const Index3& chunk : info.chunkFiles) {
            const fs::path chunkFile = mImpl->folder / chunkPath(level, chunk);
            try {
                openvdb::io::File file(chunkFile.string());
                file.open(false);
                for (auto it = file.beginName(); it != file.endName(); ++it) {
                    const std::string name = it.gridName();
                    if (name.rfind(std::string(channelName(c)) + "@", 0) != 0) continue;
                    auto brickGrid = file.readGrid(name);
                    if (c == Channel::Gradient)
                        openvdb::gridPtrCast<Vec3SGrid>(merged)->tree().merge(
                            openvdb::gridPtrCast<Vec3SGrid>(brickGrid)->tree());
                    else
                        openvdb::gridPtrCast<FloatGrid>(merged)->tree().merge(
                            openvdb::gridPtrCast<FloatGrid>(brickGrid)->tree());
                }
            } catch (const openvdb::Exception& e) {
                fail(ErrorCategory::Format, chunkFile.string(), ": cannot read (", e.what(), ")");
            }
        }
        grids.push_back(merged);
    }
    openvdb::MetaMap meta;
    meta.insertMeta("volcast_source", openvdb::StringMetadata(m.source));
    meta.insertMeta("volcast_modality", openvdb::StringMetadata(m.modality));
    try {
        openvdb::io::File file(path.string());
        file.setCompression(openvdb::io::COMPRESS_BLOSC | openvdb::io::COMPRESS_ACTIVE_MASK);
        file.write(grids, meta);
        file.close();
    } catch (const openvdb::Exception& e) {
        fail(ErrorCategory::Io, path.string(), ": cannot write (", e.what(), ")");
    }
}

}  // namespace volcast::store
