// The pieces of streaming that need no GPU: atlas slot replacement, the host brick cache, the
// level-of-detail rule and the frustum test.
#include "TestSupport.h"

#include "converters/Convert.h"
#include "core/Error.h"
#include "render/RenderSettings.h"
#include "store/Histogram2D.h"
#include "stream/AtlasSlots.h"
#include "stream/BrickCache.h"
#include "stream/Lod.h"
#include "stream/PagePlan.h"
#include "stream/SkipMap.h"
#include "synth/Phantom.h"

#include <gmock/gmock.h>
#include <nlohmann/json.hpp>

#include <cmath>
#include <random>

using namespace volcast;
using namespace volcast::stream;

TEST(AtlasSlots, FillsFreeSlotsThenEvictsTheLeastRecentlyUsed) {
    stream::AtlasSlots slots(3);
    slots.beginBatch();
    for (int64_t key : {10, 11, 12}) {
        const auto a = slots.assign(key);
        EXPECT_NE(a.slot, stream::AtlasSlots::NONE);
        EXPECT_EQ(a.evicted, stream::AtlasSlots::NONE);
    }
    // Full, and every slot belongs to this batch: nothing can be given up.
    EXPECT_EQ(slots.assign(13).slot, stream::AtlasSlots::NONE);
    slots.beginBatch();
    slots.touch(slots.find(10));  // 11 is now the oldest, then 12
    const auto a = slots.assign(13);
    EXPECT_EQ(a.evicted, 11);
    EXPECT_EQ(slots.find(11), stream::AtlasSlots::NONE);
    EXPECT_EQ(slots.find(13), a.slot);
    const auto b = slots.assign(14);
    EXPECT_EQ(b.evicted, 12);
    // 10 is the only slot not filled in this batch.
    const auto c = slots.assign(15);
    EXPECT_EQ(c.evicted, 10);
    EXPECT_EQ(slots.assign(16).slot, stream::AtlasSlots::NONE);
    slots.release(slots.find(13));
    EXPECT_EQ(slots.occupied(), 2);
    EXPECT_EQ(slots.assign(16).evicted, stream::AtlasSlots::NONE);
}

TEST(AtlasSlots, TouchInsideABatchKeepsItsSlotsPinned) {
    stream::AtlasSlots slots(2);
    slots.beginBatch();
    slots.assign(1);
    slots.beginBatch();
    slots.assign(2);
    slots.touch(slots.find(1));  // 1 becomes newer than 2, but 2 is pinned in this batch
    const auto a = slots.assign(3);
    EXPECT_EQ(a.evicted, 1);
    EXPECT_THROW(stream::AtlasSlots{0}, Error);
}

namespace {
/// A dense float32 store (no background) of @p f in 8^3 bricks at @p path.
std::filesystem::path denseStore(const std::filesystem::path& path, std::array<int64_t, 3> dims,
                                 synth::VoxelFunction f, bool storeGradient = false) {
    auto src = synth::makeFunctionSource(dims, {1, 1, 1}, DType::Float32, std::move(f), "ramp");
    ConvertOptions o;
    o.brickSize = 8;
    o.background.reset();
    o.storeGradient = storeGradient;
    convertToStore(*src, path, o);
    return path;
}
}  // namespace

TEST(BrickCache, KeepsToItsBudgetAndEvictsTheOldest) {
    test::TempDir dir;
    store::StoreReader reader(denseStore(dir / "ramp.volcast", {32, 16, 16},
                                         [](int64_t i, int64_t j, int64_t k) { return double(i + j + k); }));
    const int64_t brickBytes = 8 * 8 * 8 * 4;
    stream::BrickCache cache(reader, 3 * brickBytes);
    using K = stream::BrickCache::Kind;
    auto b0 = cache.get(0, {0, 0, 0}, K::Density);
    EXPECT_EQ(b0->density[1], 1.0f);  // voxel (1, 0, 0)
    cache.get(0, {1, 0, 0}, K::Density);
    cache.get(0, {2, 0, 0}, K::Density);
    cache.get(0, {0, 0, 0}, K::Density);  // a hit: now the newest
    EXPECT_EQ(cache.stats().hits, 1);
    cache.get(0, {3, 0, 0}, K::Density);  // evicts {1, 0, 0}, the oldest
    const auto st = cache.stats();
    EXPECT_EQ(st.misses, 4);
    EXPECT_EQ(st.evicted, 1);
    EXPECT_EQ(st.bytes, 3 * brickBytes);
    cache.get(0, {0, 0, 0}, K::Density);
    EXPECT_EQ(cache.stats().hits, 2);
    cache.get(0, {1, 0, 0}, K::Density);
    EXPECT_EQ(cache.stats().misses, 5);
    // A brick evicted while in use stays valid.
    EXPECT_EQ(b0->density[2], 2.0f);
}

namespace {
std::vector<LevelGeometry> pyramid(int64_t n, double spacing, int levels) {
    std::vector<LevelGeometry> out;
    for (int l = 0; l < levels; ++l) {
        const double s = spacing * double(1 << l);
        LevelGeometry g;
        g.dims = {n >> l, n >> l, n >> l};
        g.indexToWorld = {s, 0, 0, 0, 0, s, 0, 0, 0, 0, s, 0, 0, 0, 0, 1};
        out.push_back(g);
    }
    return out;
}
}  // namespace

TEST(Lod, CoarsestLevelWhoseVoxelsFitInAPixelAtTheNearestPoint) {
    const auto levels = pyramid(256, 1.0, 5);  // voxels 1, 2, 4, 8, 16 mm
    Camera c;
    c.target = {128, 128, 128};
    c.eye = {128, -1000, 128};  // nearest point of the box at depth 999.5 + 0.5 = 1000
    c.fovYDeg = 30;
    // Pixel at depth 1000 over 256 rows: 2 * 1000 * tan(15 deg) / 256 = 2.09 mm: level 1.
    EXPECT_NEAR(pixelFootprint(c, 256, 256, 1000), 2.0935, 1e-3);
    EXPECT_EQ(chooseLevel(c, 256, 256, levels, LOD_AUTO), 1);
    EXPECT_EQ(chooseLevel(c, 64, 64, levels, LOD_AUTO), 3);   // 8.4 mm pixels
    EXPECT_EQ(chooseLevel(c, 4096, 4096, levels, LOD_AUTO), 0);
    EXPECT_EQ(chooseLevel(c, 64, 64, levels, 0), 0);  // forced
    EXPECT_THROW(chooseLevel(c, 64, 64, levels, 5), Error);
    // Inside the volume: full resolution.
    c.eye = {128, 120, 128};
    EXPECT_EQ(chooseLevel(c, 16, 16, levels, LOD_AUTO), 0);
    // Orthographic: the footprint is the width over the pixels, wherever the volume is.
    c.eye = {128, -1e6, 128};
    c.orthographicWidth = 512;
    EXPECT_EQ(chooseLevel(c, 128, 128, levels, LOD_AUTO), 2);  // 4 mm pixels
}

TEST(Lod, FrustumTestRejectsOnlyBoxesOutside) {
    const Affine identity{1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1};
    Camera c;
    c.eye = {0, -100, 0};
    c.target = {0, 0, 0};
    c.up = {0, 0, 1};
    c.fovYDeg = 30;  // half-width at depth 100: 26.8
    EXPECT_TRUE(boxInFrustum(c, 64, 64, identity, {-1, -1, -1}, {1, 1, 1}));
    EXPECT_TRUE(boxInFrustum(c, 64, 64, identity, {20, -1, -1}, {30, 1, 1}));   // straddles
    EXPECT_FALSE(boxInFrustum(c, 64, 64, identity, {30, -1, -1}, {40, 1, 1}));  // right of it
    EXPECT_FALSE(boxInFrustum(c, 64, 64, identity, {-1, -1, 30}, {1, 1, 40}));  // above
    EXPECT_FALSE(boxInFrustum(c, 64, 64, identity, {-1, -200, -1}, {1, -150, 1}));  // behind
    // A wide image sees farther to the sides.
    EXPECT_TRUE(boxInFrustum(c, 128, 64, identity, {30, -1, -1}, {40, 1, 1}));
    c.orthographicWidth = 20;
    EXPECT_FALSE(boxInFrustum(c, 64, 64, identity, {11, -1, -1}, {12, 1, 1}));
    EXPECT_TRUE(boxInFrustum(c, 64, 64, identity, {9, -1, -1}, {12, 1, 1}));
}

TEST(Histogram2D, CountsEveryVoxelAtItsValueAndGradientMagnitude) {
    test::TempDir dir;
    // A ramp: the value grows 2 per mm along x, so |grad| is 2 everywhere (one-sided at the
    // faces too) and each x-plane's 64 voxels share one value.
    store::StoreReader reader(denseStore(dir / "ramp.volcast", {16, 8, 8},
                                         [](int64_t i, int64_t, int64_t) { return 2.0 * double(i); }));
    const store::Histogram2D h = store::histogram2D(reader, 0, 16, 4);
    EXPECT_EQ(h.valueRange[0], 0);
    EXPECT_EQ(h.valueRange[1], 30);
    EXPECT_NEAR(h.gradientRange[1], 2.0, 1e-6);
    int64_t total = 0, topRow = 0;
    for (int g = 0; g < 4; ++g)
        for (int v = 0; v < 16; ++v) {
            total += h.at(v, g);
            if (g == 3) topRow += h.at(v, g);
        }
    EXPECT_EQ(total, 16 * 8 * 8);
    EXPECT_EQ(topRow, total);  // every voxel in the top gradient bin
    EXPECT_EQ(h.at(0, 3), 64);   // x = 0: value 0
    EXPECT_EQ(h.at(15, 3), 64);  // x = 15: value 30, the last bin
    // With stored gradients the magnitudes come brick by brick from them: the same counts.
    store::StoreReader withGradient(denseStore(
        dir / "rampg.volcast", {16, 8, 8},
        [](int64_t i, int64_t, int64_t) { return 2.0 * double(i); }, true));
    EXPECT_EQ(store::histogram2D(withGradient, 0, 16, 4).counts, h.counts);

    // A sparse store: empty bricks count at (background, 0) without being read.
    auto ball = synth::makeFunctionSource({32, 32, 32}, {1, 1, 1}, DType::Int16,
                                          [](int64_t i, int64_t j, int64_t k) {
                                              return std::hypot(i - 8.0, j - 8.0, k - 8.0) < 4 ? 1000.0 : -1000.0;
                                          },
                                          "ball");
    ConvertOptions b;
    b.brickSize = 8;
    b.background = -1000.0;
    convertToStore(*ball, dir / "ball.volcast", b);
    store::StoreReader sparse(dir / "ball.volcast");
    const store::Histogram2D s = store::histogram2D(sparse, 0, 8, 8);
    int64_t all = 0;
    for (int64_t c : s.counts) all += c;
    EXPECT_EQ(all, 32 * 32 * 32);
    EXPECT_GT(s.at(0, 0), 32 * 32 * 32 - 27 * 512);  // air, flat: most of the volume
    EXPECT_GT(s.at(7, 0), 0);                         // the ball's inside
    EXPECT_THROW(store::histogram2D(sparse, 9, 8, 8), Error);
    EXPECT_THROW(store::histogram2D(sparse, 0, 0, 8), Error);
}

TEST(SkipMap, ChessboardDistanceMatchesBruteForce) {
    // Against the definition: the largest per-axis offset to the nearest visible cell.
    std::mt19937 rng(7);
    for (const std::array<int64_t, 3> dims :
         {std::array<int64_t, 3>{7, 5, 9}, {16, 1, 3}, {1, 1, 1}, {12, 12, 12}}) {
        for (double density : {0.0, 0.004, 0.05, 0.5}) {
            const size_t n = size_t(dims[0] * dims[1] * dims[2]);
            std::vector<uint8_t> cells(n);
            std::bernoulli_distribution visible(density);
            for (uint8_t& c : cells) c = visible(rng) ? 0 : 1;
            const std::vector<uint8_t> in = cells;
            chessboardDistance(cells, dims);
            for (int64_t z = 0; z < dims[2]; ++z)
                for (int64_t y = 0; y < dims[1]; ++y)
                    for (int64_t x = 0; x < dims[0]; ++x) {
                        int64_t best = SKIP_DISTANCE_MAX;
                        for (int64_t qz = 0; qz < dims[2]; ++qz)
                            for (int64_t qy = 0; qy < dims[1]; ++qy)
                                for (int64_t qx = 0; qx < dims[0]; ++qx)
                                    if (in[size_t((qz * dims[1] + qy) * dims[0] + qx)] == 0)
                                        best = std::min(best, std::max({std::abs(qx - x), std::abs(qy - y),
                                                                        std::abs(qz - z)}));
                        ASSERT_EQ(int(cells[size_t((z * dims[1] + y) * dims[0] + x)]), int(best))
                            << "cell " << x << "," << y << "," << z << " of " << dims[0] << "x"
                            << dims[1] << "x" << dims[2] << " at density " << density;
                    }
        }
    }
    // Farther than a byte holds: saturates.
    std::vector<uint8_t> line(300, 1);
    line[0] = 0;
    chessboardDistance(line, {300, 1, 1});
    EXPECT_EQ(line[1], 1);
    EXPECT_EQ(line[254], 254);
    EXPECT_EQ(line[299], SKIP_DISTANCE_MAX);
}

TEST(PagePlan, DimsThatNeedMoreMemoryThanTheMachineAreRefusedBeforeTheTableIsAllocated) {
    // A store of background only has no chunk files, so its manifest's dims are bounded by
    // nothing the files hold: 65536^3 voxels made an 8.6 G-entry page table (192 GiB with the
    // summaries) from a 2 KB store.
    test::TempDir dir;
    auto zeros = synth::makeFunctionSource(
        {32, 32, 32}, {1, 1, 1}, DType::UInt8, [](double, double, double) { return 0.0; }, "zeros");
    ConvertOptions o;
    o.pyramid = false;
    const std::filesystem::path store = dir / "zeros.volcast";
    convertToStore(*zeros, store, o);
    auto m = nlohmann::json::parse(test::fileBytes(store / "manifest.json"));
    ASSERT_EQ(m["levels"].size(), 1u);
    m["dims"] = {65536, 65536, 65536};
    m["levels"][0]["dims"] = {65536, 65536, 65536};
    m["levels"][0]["bricks"] = {2048, 2048, 2048};
    m["levels"][0]["chunks"] = {512, 512, 2048};
    test::writeBytes(store / "manifest.json", m.dump());
    const store::StoreReader reader(store);
    const TransferFunction tf = parseTransferFunction(
        R"({"type": "data", "data": {"points": [{"x": 0, "rgba": [1, 1, 1, 0]},
                                                {"x": 1, "rgba": [1, 1, 1, 1]}]}})",
        "test");
    try {
        (void)stream::planPages(reader, tf, false);
        ADD_FAILURE() << "no error";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Input);
        EXPECT_THAT(e.message(), testing::HasSubstr("zeros.volcast: 8589934592 bricks"));
        EXPECT_THAT(e.message(), testing::HasSubstr("check the manifest's dims"));
    }
}
