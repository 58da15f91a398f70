#include "store/StoreReader.h"

#include "classify/Gradient.h"
#include "core/Error.h"
#include "core/System.h"
#include "store/VdbUtil.h"

#include "store/VdbFile.h"

#include <openvdb/tools/Dense.h>

#include <list>
#include <map>

namespace fs = std::filesystem;

namespace volcast::store {
namespace {

using openvdb::Coord;
using openvdb::CoordBBox;
using openvdb::FloatGrid;
using openvdb::Vec3SGrid;

CoordBBox brickBox(const Index3& brick, const Index3& extent, int brickSize) {
    const Coord lo = vdb::brickOrigin(brick, brickSize);
    return CoordBBox(lo, lo.offsetBy(int(extent[0]) - 1, int(extent[1]) - 1, int(extent[2]) - 1));
}

using ChunkKey = std::pair<int, Index3>;

/// A chunk file in the cache: loaded once, by the first reader that needs it.
struct CachedChunk {
    std::mutex mutex;
    std::shared_ptr<const vdb::MemoryFile> file;
};

}  // namespace

struct StoreReader::Impl {
    fs::path folder;
    StoreManifest manifest;
    // Per level: density min, density max, gradient magnitude min, max (brick resolution).
    std::vector<std::array<FloatGrid::Ptr, 4>> summaries;

    // Chunk files read whole and checked, least recently used first; bounded by bytes.
    std::mutex cacheMutex;
    std::list<ChunkKey> lru;
    std::map<ChunkKey, std::pair<std::shared_ptr<CachedChunk>, std::list<ChunkKey>::iterator>>
        chunks;
    int64_t cachedBytes = 0;
    int64_t cacheBudget = DEFAULT_CHUNK_CACHE_BYTES;

    /// Reads file @p relative of the store whole, checked against the manifest's digest.
    vdb::MemoryFile load(const std::string& relative) const {
        return vdb::readStoreFile(folder, manifest, relative);
    }
    std::shared_ptr<const vdb::MemoryFile> chunk(int level, const Index3& chunk);
    void evict();
    void readSummaries();
    /// Reads the stored grid of @p channel of @p brick (extent voxels) into @p out.
    void readStored(int level, Channel channel, const Index3& brick, const Index3& extent,
                    std::vector<float>& out);
};

std::shared_ptr<const vdb::MemoryFile> StoreReader::Impl::chunk(int level, const Index3& c) {
    const ChunkKey key{level, c};
    std::shared_ptr<CachedChunk> entry;
    {
        std::lock_guard<std::mutex> lock(cacheMutex);
        auto it = chunks.find(key);
        if (it == chunks.end()) {
            lru.push_back(key);
            it = chunks
                     .emplace(key,
                              std::make_pair(std::make_shared<CachedChunk>(), std::prev(lru.end())))
                     .first;
        } else {
            lru.splice(lru.end(), lru, it->second.second);  // now the most recent
        }
        entry = it->second.first;
    }
    std::lock_guard<std::mutex> loading(entry->mutex);  // one reader loads; the others wait
    if (!entry->file) {
        entry->file = std::make_shared<const vdb::MemoryFile>(load(chunkPath(level, c)));
        std::lock_guard<std::mutex> lock(cacheMutex);
        auto it = chunks.find(key);
        if (it != chunks.end() && it->second.first == entry) {  // not evicted while loading
            cachedBytes += int64_t(entry->file->size());
            evict();
        }
    }
    return entry->file;
}

void StoreReader::Impl::evict() {
    // The newest entry stays even when it alone exceeds the budget; readers holding an
    // evicted file keep it alive until they finish.
    while (cachedBytes > cacheBudget && lru.size() > 1) {
        auto it = chunks.find(lru.front());
        std::shared_ptr<CachedChunk> entry = it->second.first;
        if (entry->mutex.try_lock()) {
            if (entry->file) cachedBytes -= int64_t(entry->file->size());
            entry->mutex.unlock();
        } else {
            break;  // being loaded: its bytes are not counted yet
        }
        chunks.erase(it);
        lru.pop_front();
    }
}

void StoreReader::Impl::readSummaries() {
    const vdb::MemoryFile file = load(SUMMARY_FILE);
    for (size_t l = 0; l < manifest.levels.size(); ++l) {
        std::array<FloatGrid::Ptr, 4> grids;
        const Channel channels[4] = {Channel::Density, Channel::Density, Channel::GradientMagnitude,
                                     Channel::GradientMagnitude};
        for (int g = 0; g < 4; ++g) {
            const std::string name = summaryGridName(int(l), channels[g], g % 2 == 1);
            grids[size_t(g)] = openvdb::gridPtrCast<FloatGrid>(file.readGrid(name));
            if (!grids[size_t(g)])
                fail(ErrorCategory::Format, file.name(), ": grid ", name, " is not a float grid");
        }
        summaries.push_back(grids);
    }
}

StoreReader::StoreReader(const fs::path& folder) : mImpl(std::make_unique<Impl>()) {
    vdb::initOnce();
    mImpl->folder = folder;
    if (!fs::is_directory(folder))
        fail(ErrorCategory::Io, folder.string(), ": not a volcast store (no such folder)");
    mImpl->manifest = readManifest(folder / MANIFEST_FILE);
    mImpl->readSummaries();
}

StoreReader::StoreReader(fs::path folder, StoreManifest manifest,
                         const std::vector<std::vector<std::pair<Index3, BrickSummary>>>& bricks)
    : mImpl(std::make_unique<Impl>()) {
    vdb::initOnce();
    mImpl->folder = std::move(folder);
    mImpl->manifest = std::move(manifest);
    CHECK_EQ(bricks.size(), mImpl->manifest.levels.size());
    for (const auto& level : bricks) {
        std::array<FloatGrid::Ptr, 4> grids;
        for (auto& g : grids) g = FloatGrid::create(0.0f);
        for (const auto& [b, s] : level) {
            const Coord c{int(b[0]), int(b[1]), int(b[2])};
            grids[0]->tree().setValueOn(c, s.densityMin);
            grids[1]->tree().setValueOn(c, s.densityMax);
            grids[2]->tree().setValueOn(c, s.gradientMagnitudeMin);
            grids[3]->tree().setValueOn(c, s.gradientMagnitudeMax);
        }
        mImpl->summaries.push_back(grids);
    }
}

StoreReader::~StoreReader() = default;

const StoreManifest& StoreReader::manifest() const {
    return mImpl->manifest;
}
const fs::path& StoreReader::folder() const {
    return mImpl->folder;
}

void StoreReader::setChunkCacheBudget(int64_t bytes) {
    std::lock_guard<std::mutex> lock(mImpl->cacheMutex);
    mImpl->cacheBudget = std::max<int64_t>(bytes, 0);
    mImpl->evict();
}

int64_t StoreReader::chunkCacheBudget() const {
    return mImpl->cacheBudget;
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
    const std::string name = brickGridName(channel, brick);
    openvdb::GridBase::Ptr grid;
    try {
        grid = chunk(level, chunkOf(brick, manifest.chunkBricks))->readGrid(name);
    } catch (const Error& e) {
        fail(e.category(), e.message(), " (reading brick ", brick[0], ",", brick[1], ",", brick[2],
             " of level ", level, ")");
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
    const int64_t bytes = layout.voxelCount() * comps * int64_t(sizeof(float));
    if (bytes > physicalMemoryBytes() / 2)
        fail(ErrorCategory::Usage, mImpl->folder.string(), ": level ", level, " is ",
             formatBytes(bytes),
             " as floats, more than half this machine's memory: read it by bricks");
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
            const vdb::MemoryFile file = mImpl->load(chunkPath(level, chunk));
            for (const std::string& name : file.gridNames()) {
                if (name.rfind(std::string(channelName(c)) + "@", 0) != 0) continue;
                auto brickGrid = file.readGrid(name);
                if (c == Channel::Gradient)
                    openvdb::gridPtrCast<Vec3SGrid>(merged)->tree().merge(
                        openvdb::gridPtrCast<Vec3SGrid>(brickGrid)->tree());
                else
                    openvdb::gridPtrCast<FloatGrid>(merged)->tree().merge(
                        openvdb::gridPtrCast<FloatGrid>(brickGrid)->tree());
            }
        }
        grids.push_back(merged);
    }
    openvdb::MetaMap meta;
    meta.insertMeta("volcast_source", openvdb::StringMetadata(m.source));
    meta.insertMeta("volcast_modality", openvdb::StringMetadata(m.modality));
    vdb::writeFile(path, grids, meta,
                   openvdb::io::COMPRESS_BLOSC | openvdb::io::COMPRESS_ACTIVE_MASK);
}

}  // namespace volcast::store
