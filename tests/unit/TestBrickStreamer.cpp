// The streaming core without a GPU: a fake backend holds the atlas and the page table as plain
// arrays, so what the streamer sends can be checked texel by texel and entry by entry.
#include "TestSupport.h"

#include "classify/TransferFunction.h"
#include "converters/Convert.h"
#include "core/Error.h"
#include "stream/AtlasLayout.h"
#include "stream/BrickStreamer.h"
#include "stream/SlotFill.h"
#include "synth/Phantom.h"

#include "include/Shared.h"

#include <algorithm>
#include <cstring>
#include <set>

using namespace volcast;
using namespace volcast::stream;

namespace {

/// The device side of a backend: every slot's density texels (r32f) and the page table.
class FakeBackend : public AtlasBackend {
public:
    explicit FakeBackend(const BrickStreamer& s)
        : slots(size_t(s.shape().capacity)),
          pages(s.pages()),
          mStreamer(s),
          mStaging(size_t(s.batchSlots() * s.slot().bytes())) {}

    uint8_t* staging() override { return mStaging.data(); }
    void upload(std::span<const int64_t> to, std::span<const PageRun> runs,
                const uint32_t* source) override {
        const SlotFormat& f = mStreamer.slot();
        for (size_t i = 0; i < to.size(); ++i) {
            auto& texels = slots[size_t(to[i])];
            texels.resize(size_t(f.texels));
            std::memcpy(texels.data(), mStaging.data() + f.densityOffset(int64_t(i)),
                        size_t(f.densityBytes()));
        }
        for (const PageRun& r : runs)
            std::copy(source + r.first, source + r.first + r.count, pages.begin() + r.first);
        ++uploads;
        slotsUploaded += int64_t(to.size());
    }

    /// The slot that page @p page points to, or -1.
    int64_t slotOf(int64_t page) const {
        const uint32_t code = pages[size_t(page)] & gpu::PAGE_SLOT_MASK;
        if (code == gpu::PAGE_NO_SLOT) return -1;
        const Index3& g = mStreamer.shape().grid;
        const int64_t x = code & 1023u, y = (code >> 10) & 1023u, z = code >> 20;
        return x + g[0] * (y + g[1] * z);
    }

    std::vector<std::vector<float>> slots;
    std::vector<uint32_t> pages;
    int uploads = 0;
    int64_t slotsUploaded = 0;

private:
    const BrickStreamer& mStreamer;
    std::vector<uint8_t> mStaging;
};

/// Every voxel's value tells where it is.
double voxel(int64_t i, int64_t j, int64_t k) {
    return double(i + 100 * j + 10000 * k);
}
/// The value is x alone: a TF cuts the volume along x.
double alongX(int64_t i, int64_t, int64_t) {
    return double(i);
}

/// A dense float32 store of @p f in 8^3 bricks, one brick per chunk file, no pyramid.
std::filesystem::path rampStore(const std::filesystem::path& path, std::array<int64_t, 3> dims,
                                synth::VoxelFunction f = voxel) {
    auto src = synth::makeFunctionSource(dims, {1, 1, 1}, DType::Float32, std::move(f), "ramp");
    ConvertOptions o;
    o.brickSize = 8;
    o.chunkBricks = {1, 1, 1};
    o.background.reset();
    o.pyramid = false;
    convertToStore(*src, path, o);
    return path;
}

/// Unshaded, white, opacity @p a0 at @p x0 and @p a1 at @p x1 (constant beyond).
TransferFunction ramp(double x0, double a0, double x1, double a1) {
    return parseTransferFunction(
        str(R"({"type": "data", "data": {"points": [{"x": )", x0, R"(, "rgba": [1, 1, 1, )", a0,
            R"(]}, {"x": )", x1, R"(, "rgba": [1, 1, 1, )", a1,
            R"(]}]}, "shading": {"model": "none"}})"),
        "ramp");
}

/// Opaque over the whole ramp: every brick is visible.
TransferFunction opaque() {
    return ramp(0, 1, 200000, 1);
}

StreamBudget budget(int64_t slots, const BrickStreamer* like = nullptr) {
    StreamBudget b;
    b.gpuBytes = like ? slots * like->slot().bytes() : int64_t(1) << 30;
    b.hostBytes = int64_t(64) << 20;
    return b;
}

std::vector<int64_t> allPages(const BrickStreamer& s, int level) {
    std::vector<int64_t> p;
    for (int64_t i = 0; i < s.plan(level).layout.brickCount(); ++i)
        p.push_back(s.plan(level).offset + i);
    return p;
}

}  // namespace

TEST(BrickStreamer, LoadsEachBrickWithAnApronOfItsNeighboursClampedAtTheFaces) {
    test::TempDir dir;
    const std::array<int64_t, 3> dims{20, 16, 11};  // partial bricks on x and z
    store::StoreReader reader(rampStore(dir / "ramp.volcast", dims));
    RenderSettings s;
    BrickStreamer streamer(reader, opaque(), s, budget(0), AtlasLimits{});
    FakeBackend device(streamer);
    const SlotFormat& f = streamer.slot();
    ASSERT_EQ(f.apron, 1);  // trilinear only
    ASSERT_EQ(streamer.plan(0).visible, 3 * 2 * 2);
    LoadStats st;
    const auto leftover = streamer.load(0, allPages(streamer, 0), device, st);
    EXPECT_TRUE(leftover.empty());
    EXPECT_EQ(st.uploaded, 12);
    EXPECT_EQ(st.evicted, 0);
    EXPECT_EQ(device.pages, streamer.pages());
    EXPECT_EQ(streamer.resident(0), 12);
    std::set<int64_t> used;
    for (int64_t page : allPages(streamer, 0)) {
        const Index3 b = brickOfPage(streamer.plan(0).layout, page);
        const int64_t slot = device.slotOf(page);
        ASSERT_GE(slot, 0);
        EXPECT_TRUE(used.insert(slot).second) << "slot " << slot << " holds two bricks";
        const auto& t = device.slots[size_t(slot)];
        for (int z = 0; z < f.edge; ++z)
            for (int y = 0; y < f.edge; ++y)
                for (int x = 0; x < f.edge; ++x) {
                    const int64_t i = std::clamp<int64_t>(b[0] * 8 + x - 1, 0, dims[0] - 1);
                    const int64_t j = std::clamp<int64_t>(b[1] * 8 + y - 1, 0, dims[1] - 1);
                    const int64_t k = std::clamp<int64_t>(b[2] * 8 + z - 1, 0, dims[2] - 1);
                    ASSERT_EQ(t[size_t(x + f.edge * (y + f.edge * z))], voxel(i, j, k))
                        << "brick " << b[0] << "," << b[1] << "," << b[2] << " texel " << x << ","
                        << y << "," << z;
                }
    }
}

TEST(BrickStreamer, EvictsTheLeastRecentlySampledBrickAndTellsTheDevice) {
    test::TempDir dir;
    store::StoreReader reader(rampStore(dir / "ramp.volcast", {32, 8, 8}));
    RenderSettings s;
    const BrickStreamer probe(reader, opaque(), s, budget(0), AtlasLimits{});
    BrickStreamer streamer(reader, opaque(), s, budget(3, &probe), AtlasLimits{});
    ASSERT_EQ(streamer.shape().capacity, 3);
    FakeBackend device(streamer);
    LoadStats st;
    EXPECT_TRUE(streamer.load(0, {0, 1}, device, st).empty());
    // A pass sampled brick 0 (stamp 7) and requested 2 and 3; brick 1 is the oldest now.
    std::vector<uint32_t> marks(size_t(2 * streamer.pageCount()), 0);
    marks[2] = marks[3] = 7;
    marks[size_t(streamer.pageCount()) + 0] = 7;
    marks[1] = 6;  // an older pass's request
    const auto requested = streamer.takeRequests(0, marks.data(), 7);
    EXPECT_EQ(requested, (std::vector<int64_t>{2, 3}));
    EXPECT_TRUE(streamer.load(0, requested, device, st).empty());
    EXPECT_EQ(st.evicted, 1);
    EXPECT_EQ(device.slotOf(1), -1);
    for (int64_t p : {0, 2, 3}) EXPECT_GE(device.slotOf(p), 0) << p;
    EXPECT_EQ(device.pages, streamer.pages());
    // More requests than slots: the slots filled in one load are never given up within it.
    const auto left = streamer.load(0, {1, 0, 2, 3}, device, st);
    EXPECT_EQ(left.size(), 1u);
    EXPECT_EQ(streamer.resident(0), 3);
    EXPECT_EQ(device.pages, streamer.pages());
}

TEST(BrickStreamer, CapsUploadsPerPassAndReturnsTheRest) {
    test::TempDir dir;
    store::StoreReader reader(rampStore(dir / "ramp.volcast", {32, 16, 8}));
    RenderSettings s;
    StreamBudget b = budget(0);
    b.maxUploadsPerPass = 3;
    BrickStreamer streamer(reader, opaque(), s, b, AtlasLimits{});
    FakeBackend device(streamer);
    LoadStats st;
    const auto left = streamer.load(0, allPages(streamer, 0), device, st);
    EXPECT_EQ(st.uploaded, 3);
    EXPECT_EQ(left, (std::vector<int64_t>{3, 4, 5, 6, 7}));
    // What is left is worth decoding ahead: it fits the host cache with its neighbours.
    auto prefetch = left;
    streamer.trimPrefetch(prefetch);
    EXPECT_EQ(prefetch, left);
}

TEST(BrickStreamer, BricksTheTfHidesAreNeverPlannedAndATfChangeFreesTheirSlots) {
    test::TempDir dir;
    store::StoreReader reader(rampStore(dir / "ramp.volcast", {32, 8, 8}, alongX));
    RenderSettings s;
    // Opaque from 20 up. A brick is decided on the ranges of itself and its 26 neighbours
    // (aprons reach into them): bricks 1, 2 and 3 may show, brick 0 (x < 16 around it) not.
    const TransferFunction high = ramp(19.5, 0, 20, 1);
    // Opaque up to 5: bricks 0 and 1 may show, 2 and 3 (x >= 8 around them) not.
    const TransferFunction low = ramp(5, 1, 5.5, 0);
    BrickStreamer streamer(reader, high, s, budget(0), AtlasLimits{});
    FakeBackend device(streamer);
    EXPECT_EQ(streamer.plan(0).visible, 3);
    EXPECT_EQ(streamer.plan(0).transparent, 1);
    EXPECT_TRUE(device.pages[0] & gpu::PAGE_SKIP);
    EXPECT_FALSE(device.pages[1] & gpu::PAGE_SKIP);
    LoadStats st;
    streamer.load(0, {2, 3}, device, st);
    ASSERT_GE(device.slotOf(3), 0);
    // Brick 3 becomes transparent: its slot is free; brick 0 becomes visible, not resident.
    streamer.setTransferFunction(low, device);
    EXPECT_EQ(device.pages, streamer.pages());
    EXPECT_EQ(device.slotOf(3), -1);
    EXPECT_TRUE(device.pages[3] & gpu::PAGE_SKIP);
    EXPECT_FALSE(device.pages[0] & gpu::PAGE_SKIP);
    EXPECT_EQ(device.slotOf(0), -1);
    EXPECT_EQ(streamer.resident(0), 0);
}

TEST(BrickStreamer, AFailedReadLeavesTheAtlasAndPageTableConsistent) {
    test::TempDir dir;
    const auto path = rampStore(dir / "ramp.volcast", {32, 8, 8});
    store::StoreReader reader(path);
    RenderSettings s;
    const BrickStreamer probe(reader, opaque(), s, budget(0), AtlasLimits{});
    BrickStreamer streamer(reader, opaque(), s, budget(2, &probe), AtlasLimits{});
    FakeBackend device(streamer);
    LoadStats st;
    streamer.load(0, {0, 1}, device, st);
    std::filesystem::remove(path / "L0" / "c_3_0_0.vdb");
    // Bricks 2 and 3 evict 0 and 1; brick 2's apron needs brick 3, whose chunk is gone.
    try {
        streamer.load(0, {2, 3}, device, st);
        FAIL() << "expected an error";
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("c_3_0_0.vdb"), std::string::npos) << e.what();
    }
    EXPECT_EQ(device.pages, streamer.pages());
    for (int64_t p = 0; p < 4; ++p) EXPECT_EQ(device.slotOf(p), -1) << p;
    EXPECT_EQ(streamer.resident(0), 0);
    // The freed slots take other bricks.
    EXPECT_TRUE(streamer.load(0, {0, 1}, device, st).empty());
    EXPECT_EQ(device.pages, streamer.pages());
}

TEST(BrickStreamer, SkipMapHidesTransparentBricksAndKeepsMissingOnesVisible) {
    test::TempDir dir;
    store::StoreReader reader(rampStore(dir / "ramp.volcast", {64, 8, 8}, alongX));
    RenderSettings s;
    const TransferFunction high = ramp(55.5, 0, 56, 1);
    BrickStreamer streamer(reader, high, s, budget(0), AtlasLimits{});
    // 8^3 bricks have one 8^3 cell each: one cell per brick along x.
    ASSERT_EQ(cellEdge(8), 8);
    EXPECT_EQ(streamer.skipCells(0), (Index3{8, 1, 1}));
    EXPECT_FALSE(streamer.skipMapCurrent(0));
    const auto cells = streamer.buildSkipMap(0);
    // Bricks 0..5 are transparent (brick 6's apron reaches 56): distances 7 - 1 .. 1 to brick 6.
    EXPECT_EQ(cells, (std::vector<uint8_t>{6, 5, 4, 3, 2, 1, 0, 0}));
    streamer.skipMapSent(0);
    EXPECT_TRUE(streamer.skipMapCurrent(0));
    FakeBackend device(streamer);
    LoadStats st;
    streamer.load(0, {6}, device, st);
    EXPECT_FALSE(streamer.skipMapCurrent(0));  // a resident brick's cells are known now
}

TEST(AtlasLayout, ABudgetBuysWholeSlotsWithinTheImageLimits) {
    SlotFormat f;
    f.brickSize = 32;
    f.apron = 1;
    f.edge = 34;
    f.texels = 34 * 34 * 34;
    f.densityTexelBytes = 4;
    const int64_t slot = f.bytes();
    EXPECT_EQ(atlasShape(10 * slot + slot / 2, f, 1000, {}).capacity, 10);
    EXPECT_EQ(atlasShape(10 * slot, f, 4, {}).capacity, 4);  // no more than can be visible
    AtlasLimits small;
    small.maxImageDimension = 3 * 34 + 1;  // 3 slots per axis
    const AtlasShape s = atlasShape(1000 * slot, f, 1000, small);
    EXPECT_EQ(s.capacity, 27);
    EXPECT_EQ(s.grid, (Index3{3, 3, 3}));
    EXPECT_LE(s.extent(f)[0], int64_t(small.maxImageDimension));
    EXPECT_EQ(s.origin(26, f), (Index3{68, 68, 68}));
    EXPECT_EQ(packSlot(s, 26), 2u | 2u << 10 | 2u << 20);
    try {
        atlasShape(slot - 1, f, 1000, {});
        FAIL() << "expected an error";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Usage);
        EXPECT_NE(std::string(e.what()).find("less than one atlas slot"), std::string::npos);
    }
}

TEST(AtlasLayout, TheApronCoversTheStencilAndPrecomputedGradientsNeedTheirChannel) {
    test::TempDir dir;
    store::StoreReader reader(rampStore(dir / "ramp.volcast", {16, 8, 8}));
    const TransferFunction shaded = parseTransferFunction(R"({"type": "data", "data": {"points": [
        {"x": 0, "rgba": [1, 1, 1, 1]}, {"x": 200000, "rgba": [1, 1, 1, 1]}]}})",
                                                          "shaded");
    RenderSettings s;
    s.gradient = GradientMode::DynamicCd6;
    s.gradientDistance = 1.5;
    EXPECT_EQ(stencilApron(shaded, s), 3);    // ceil(1.5) + 1
    EXPECT_EQ(stencilApron(opaque(), s), 1);  // no gradient read: trilinear only
    const SlotFormat f = slotFormat(shaded, s, reader.manifest(), "ramp");
    EXPECT_EQ(f.edge, 8 + 2 * 3);
    EXPECT_FALSE(f.gradient);
    s.gradient = GradientMode::PrecomputedCd6;
    try {
        slotFormat(shaded, s, reader.manifest(), "ramp");
        FAIL() << "expected an error";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Usage);
        EXPECT_NE(std::string(e.what()).find("ramp"), std::string::npos) << e.what();
    }
}

TEST(BrickStreamer, TheHostBudgetHoldsTheChunkCacheAndTheDecodedBricks) {
    test::TempDir dir;
    store::StoreReader reader(rampStore(dir / "ramp.volcast", {32, 16, 8}));
    RenderSettings s;
    StreamBudget b = budget(0);  // 64 MiB: a quarter for compressed chunks
    {
        BrickStreamer streamer(reader, opaque(), s, b, AtlasLimits{});
        EXPECT_EQ(reader.chunkCacheBudget(), int64_t(16) << 20);
        EXPECT_EQ(streamer.hostBudget(), int64_t(48) << 20);
    }
    b.hostBytes = int64_t(4) << 30;  // the chunks' share stops at the reader's default
    BrickStreamer streamer(reader, opaque(), s, b, AtlasLimits{});
    EXPECT_EQ(reader.chunkCacheBudget(), store::StoreReader::DEFAULT_CHUNK_CACHE_BYTES);
    EXPECT_EQ(streamer.hostBudget(), b.hostBytes - store::StoreReader::DEFAULT_CHUNK_CACHE_BYTES);
}
