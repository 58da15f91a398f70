// The brick store: round trips, chunk/brick invariance, summaries, pyramid, sparse reads.
#include "TestSupport.h"

#include "converters/Convert.h"
#include "converters/raw/RawReader.h"
#include "core/Error.h"
#include "core/System.h"
#include "store/MagnitudeHistogram.h"
#include "store/StoreReader.h"
#include "synth/Phantom.h"

#include <gmock/gmock.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <limits>
#include <optional>

using namespace volcast;
using store::Channel;
using store::Index3;
using store::StoreReader;

namespace {

/// A smooth field with a zero background region (x < 4) so stores are sparse, on odd dims so
/// bricks and pyramid levels have partial edges.
std::unique_ptr<VolumeSource> testField(std::array<int64_t, 3> dims = {37, 29, 21},
                                        DType dtype = DType::Float32) {
    return synth::makeFunctionSource(dims, {0.7, 1.1, 1.9}, dtype,
                                     [](int64_t i, int64_t j, int64_t k) {
                                         if (i < 4) return 0.0;
                                         return 100 + 40 * std::sin(0.3 * i) * std::cos(0.2 * j) +
                                                3.0 * k;
                                     },
                                     "test-field");
}

ConvertOptions smallBricks(int brickSize, Index3 chunkBricks) {
    ConvertOptions o;
    o.brickSize = brickSize;
    o.chunkBricks = chunkBricks;
    o.storeGradient = true;
    return o;
}

}  // namespace

TEST(BrickStore, RoundTripIsExactAndSparse) {
    test::TempDir dir;
    auto src = testField();
    convertToStore(*src, dir / "s.volcast", smallBricks(8, {2, 2, 1}));
    StoreReader reader(dir / "s.volcast");
    const auto& m = reader.manifest();
    const std::vector<float> density = reader.readLevel(0, Channel::Density);
    src->rewind();
    std::vector<float> expected(density.size());
    src->readPlanes(src->info().dims[2], expected.data());
    ASSERT_EQ(density, expected);  // bit-exact
    int64_t nonBackground = 0;
    for (float v : expected) nonBackground += v != 0.0f;
    EXPECT_EQ(m.levels[0].activeVoxels, nonBackground);
    EXPECT_EQ(m.valueRange[0], 0.0);
    EXPECT_GT(m.valueRange[1], 100.0);
    int64_t histogramTotal = 0;
    for (int64_t c : m.histogram.counts) histogramTotal += c;
    EXPECT_EQ(histogramTotal, int64_t(expected.size()));
}

TEST(BrickStore, ChunkAndBrickLayoutDoNotChangeAnyValue) {
    test::TempDir dir;
    auto a = testField(), b = testField();
    convertToStore(*a, dir / "a.volcast", smallBricks(8, {1, 1, 1}));
    convertToStore(*b, dir / "b.volcast", smallBricks(16, {3, 2, 2}));
    StoreReader ra(dir / "a.volcast"), rb(dir / "b.volcast");
    // Brick 8 gives 37,19,10,5 (4 levels); brick 16 gives 37,19,10 (3 levels): compare common.
    ASSERT_EQ(ra.manifest().levels.size(), 4u);
    ASSERT_EQ(rb.manifest().levels.size(), 3u);
    const size_t common = std::min(ra.manifest().levels.size(), rb.manifest().levels.size());
    for (size_t l = 0; l < common; ++l)
        for (Channel c : {Channel::Density, Channel::GradientMagnitude, Channel::Gradient})
            EXPECT_EQ(ra.readLevel(int(l), c), rb.readLevel(int(l), c))
                << "level " << l << " " << store::channelName(c);
}

TEST(BrickStore, SummariesBoundEveryBrick) {
    test::TempDir dir;
    auto src = testField();
    convertToStore(*src, dir / "s.volcast", smallBricks(8, {2, 2, 2}));
    StoreReader reader(dir / "s.volcast");
    const auto& m = reader.manifest();
    for (const auto& level : m.levels) {
        const auto& L = level.layout;
        std::vector<float> d, g;
        for (int64_t bz = 0; bz < L.bricks[2]; ++bz)
            for (int64_t by = 0; by < L.bricks[1]; ++by)
                for (int64_t bx = 0; bx < L.bricks[0]; ++bx) {
                    const Index3 b{bx, by, bz};
                    reader.readBrick(L.level, Channel::Density, b, d);
                    reader.readBrick(L.level, Channel::GradientMagnitude, b, g);
                    const auto s = reader.brickSummary(L.level, b);
                    const auto [dmin, dmax] = std::minmax_element(d.begin(), d.end());
                    const auto [gmin, gmax] = std::minmax_element(g.begin(), g.end());
                    if (s.empty) {
                        EXPECT_EQ(*dmin, 0.0f);
                        EXPECT_EQ(*dmax, 0.0f);
                        EXPECT_EQ(*gmax, 0.0f);
                        continue;
                    }
                    EXPECT_EQ(s.densityMin, *dmin);
                    EXPECT_EQ(s.densityMax, *dmax);
                    EXPECT_EQ(s.gradientMagnitudeMin, *gmin);
                    EXPECT_EQ(s.gradientMagnitudeMax, *gmax);
                }
    }
    // The x < 4 slab is background with zero gradient except next to x = 4: brick 0 along x
    // is not empty (it holds x = 4..7), so check an all-background store instead.
    auto empty = synth::makeFunctionSource({20, 20, 20}, {1, 1, 1}, DType::UInt8,
                                           [](int64_t, int64_t, int64_t) { return 0.0; }, "zeros");
    convertToStore(*empty, dir / "e.volcast", smallBricks(8, {1, 1, 1}));
    StoreReader e(dir / "e.volcast");
    EXPECT_EQ(e.manifest().levels[0].nonEmptyBricks, 0);
    EXPECT_TRUE(e.manifest().levels[0].chunkFiles.empty());  // empty space costs no file
    EXPECT_TRUE(e.brickSummary(0, {1, 1, 1}).empty);
}

TEST(BrickStore, PyramidLevelsAreBoxFilteredWithTheirOwnGradients) {
    test::TempDir dir;
    auto src = testField({19, 14, 11});
    ConvertOptions o = smallBricks(8, {1, 1, 1});
    o.background.reset();  // dense
    convertToStore(*src, dir / "p.volcast", o);
    StoreReader r(dir / "p.volcast");
    const auto& m = r.manifest();
    ASSERT_GE(m.levels.size(), 2u);
    const auto d0 = r.readLevel(0, Channel::Density);
    const auto d1 = r.readLevel(1, Channel::Density);
    const auto g1 = r.readLevel(1, Channel::GradientMagnitude);
    const Index3 n0 = m.levels[0].layout.dims, n1 = m.levels[1].layout.dims;
    EXPECT_EQ(n1, (Index3{10, 7, 6}));
    auto at0 = [&](int64_t i, int64_t j, int64_t k) {
        i = std::min(i, n0[0] - 1), j = std::min(j, n0[1] - 1), k = std::min(k, n0[2] - 1);
        return double(d0[size_t(i + n0[0] * (j + n0[1] * k))]);
    };
    auto at1 = [&](const std::vector<float>& v, int64_t i, int64_t j, int64_t k) {
        return double(v[size_t(i + n1[0] * (j + n1[1] * k))]);
    };
    for (int64_t k = 0; k < n1[2]; ++k)
        for (int64_t j = 0; j < n1[1]; ++j)
            for (int64_t i = 0; i < n1[0]; ++i) {
                double sum = 0;
                for (int dz = 0; dz < 2; ++dz)
                    for (int dy = 0; dy < 2; ++dy)
                        for (int dx = 0; dx < 2; ++dx) sum += at0(2 * i + dx, 2 * j + dy, 2 * k + dz);
                ASSERT_FLOAT_EQ(float(at1(d1, i, j, k)), float(sum / 8)) << i << "," << j << "," << k;
            }
    // Level-1 gradient magnitude: cd6 of level-1 voxels at level-1 spacing (2x level 0).
    const auto sp = m.levels[1].spacingMm;
    EXPECT_DOUBLE_EQ(sp[0], 1.4);
    const int64_t i = 4, j = 3, k = 2;
    const double gx = (at1(d1, i + 1, j, k) - at1(d1, i - 1, j, k)) / (2 * sp[0]);
    const double gy = (at1(d1, i, j + 1, k) - at1(d1, i, j - 1, k)) / (2 * sp[1]);
    const double gz = (at1(d1, i, j, k + 1) - at1(d1, i, j, k - 1)) / (2 * sp[2]);
    EXPECT_NEAR(at1(g1, i, j, k), std::sqrt(gx * gx + gy * gy + gz * gz), 1e-4);
    // Level transforms: level-1 voxel 0 is the centre of level-0 voxels 0 and 1.
    EXPECT_DOUBLE_EQ(m.levels[1].indexToWorld[3], m.originMm[0] + 0.5 * m.spacingMm[0]);
    EXPECT_DOUBLE_EQ(m.levels[1].indexToWorld[0], 2 * m.spacingMm[0]);
}

TEST(BrickStore, BytesReadGrowWithChunksRequestedNotWithStore) {
    test::TempDir dir;
    // 128^2 x 256 dense noise-like data (incompressible enough) in chunks of 4x4x1 bricks of 32.
    auto src = synth::makeFunctionSource(
        {128, 128, 256}, {1, 1, 1}, DType::Float32,
        [](int64_t i, int64_t j, int64_t k) {
            return double((i * 7919 + j * 104729 + k * 1299709) % 1000) + 1;
        },
        "noise");
    ConvertOptions o = smallBricks(32, {4, 4, 1});
    o.storeGradient = false;
    o.pyramid = false;
    convertToStore(*src, dir / "n.volcast", o);
    int64_t storeBytes = 0;
    for (const auto& e : std::filesystem::recursive_directory_iterator(dir / "n.volcast"))
        if (e.is_regular_file()) storeBytes += int64_t(e.file_size());
    StoreReader r(dir / "n.volcast");
    auto chunkBytes = [&](const Index3& c) {
        return r.manifest().digest(store::chunkPath(0, c))->bytes;
    };
    std::vector<float> brick;
    auto bytesToRead = [&](const Index3& b) {
        const int64_t before = processBytesRead();
        r.readBrick(0, Channel::Density, b, brick);
        return processBytesRead() - before;
    };
    ASSERT_GE(processBytesRead(), 0) << "/proc/self/io is not readable here";
    // Reading /proc/self/io counts its own few bytes.
    const int64_t probe = 256;
    // A brick costs one read of its chunk file, a small part of the store ...
    const int64_t first = bytesToRead({1, 2, 3});
    EXPECT_EQ(brick[0], float(((32 * 7919 + 64 * 104729 + 96 * 1299709) % 1000) + 1));
    EXPECT_GE(first, chunkBytes({0, 0, 3}));
    EXPECT_LT(first, chunkBytes({0, 0, 3}) + probe);
    EXPECT_LT(8 * first, storeBytes);
    // ... its neighbours in the chunk cost nothing more, and a brick of another chunk costs
    // that chunk.
    EXPECT_LT(bytesToRead({2, 2, 3}), probe);
    const int64_t other = bytesToRead({0, 0, 5});
    EXPECT_GE(other, chunkBytes({0, 0, 5}));
    EXPECT_LT(other, chunkBytes({0, 0, 5}) + probe);
}

TEST(BrickStore, MissingChunkIsAClearError) {
    test::TempDir dir;
    auto src = testField();
    convertToStore(*src, dir / "s.volcast", smallBricks(8, {2, 2, 1}));
    StoreReader r(dir / "s.volcast");
    const auto& chunk = r.manifest().levels[0].chunkFiles.back();
    std::filesystem::remove(dir / "s.volcast" / store::chunkPath(0, chunk));
    const Index3 brick{chunk[0] * 2, chunk[1] * 2, chunk[2]};
    std::vector<float> out;
    try {
        r.readBrick(0, Channel::Density, brick, out);
        FAIL() << "no error for a missing chunk";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Format);
        EXPECT_THAT(e.message(), testing::HasSubstr(store::chunkPath(0, chunk)));
        EXPECT_THAT(e.message(), testing::HasSubstr("brick"));
    }
}

TEST(BrickStore, CorruptManifestIsAClearError) {
    test::TempDir dir;
    auto src = testField();
    convertToStore(*src, dir / "s.volcast", smallBricks(8, {2, 2, 1}));
    const auto manifest = dir / "s.volcast" / store::MANIFEST_FILE;
    std::filesystem::resize_file(manifest, std::filesystem::file_size(manifest) / 2);
    try {
        StoreReader r(dir / "s.volcast");
        FAIL() << "no error for a truncated manifest";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Format);
        EXPECT_THAT(e.message(), testing::HasSubstr("manifest.json"));
    }
}

TEST(Convert, NanPolicyIsHonoured) {
    test::TempDir dir;
    auto make = [] {
        return synth::makeFunctionSource({10, 10, 10}, {1, 1, 1}, DType::Float32,
                                         [](int64_t i, int64_t j, int64_t k) {
                                             if (i == 3 && j == 4 && k == 5)
                                                 return std::numeric_limits<double>::quiet_NaN();
                                             if (i == 6 && j == 1 && k == 2)
                                                 return std::numeric_limits<double>::infinity();
                                             return double(i + j + k);
                                         },
                                         "nan-field");
    };
    auto src = make();
    try {
        convertToStore(*src, dir / "x.volcast", ConvertOptions{});
        FAIL() << "NaN accepted silently";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Input);
        EXPECT_THAT(e.message(), testing::HasSubstr("nan-field"));
        EXPECT_THAT(e.message(), testing::HasSubstr("(6, 1, 2) is inf"));  // first in file order
    }
    EXPECT_TRUE(std::filesystem::is_empty(dir.path()));  // nothing left behind
    ConvertOptions o;
    o.nanPolicy = NanPolicy::Background;
    o.storeGradient = true;  // to read the magnitudes back
    auto again = make();
    const auto s = convertToStore(*again, dir / "y.volcast", o);
    EXPECT_EQ(s.nanVoxelsReplaced, 2);
    StoreReader r(dir / "y.volcast");
    EXPECT_EQ(r.manifest().nanVoxelsReplaced, 2);
    for (float v : r.readLevel(0, Channel::GradientMagnitude)) ASSERT_TRUE(std::isfinite(v));
    EXPECT_EQ(r.readLevel(0, Channel::Density)[3 + 10 * (4 + 10 * 5)], 0.0f);
}

namespace {

/// CT-like: air at -1000 with noise in [-30, 30] (never one value), a ball of 40 inside.
std::unique_ptr<VolumeSource> noisyAirBall() {
    return synth::makeFunctionSource(
        {40, 40, 40}, {1, 1, 1}, DType::Int16,
        [](int64_t i, int64_t j, int64_t k) {
            if (std::hypot(i - 20.0, j - 20.0, k - 20.0) < 10) return 40.0;
            return -1030.0 + double((i * 7 + j * 13 + k * 29) % 61);
        },
        "noisy-air");
}

}  // namespace

TEST(Convert, ABackgroundRangeMakesNoisyAirInactiveAndIsRecorded) {
    test::TempDir dir;
    int64_t ball = 0;
    for (int64_t k = 0; k < 40; ++k)
        for (int64_t j = 0; j < 40; ++j)
            for (int64_t i = 0; i < 40; ++i) ball += std::hypot(i - 20.0, j - 20.0, k - 20.0) < 10;
    const int64_t voxels = 40 * 40 * 40, air = voxels - ball;

    // Exact-match background: the noise keeps every voxel active, and the summary says what
    // the range would do.
    auto exact = noisyAirBall();
    ConvertOptions o;
    o.background = -1000.0;
    const ConvertSummary dense = convertToStore(*exact, dir / "dense.volcast", o);
    EXPECT_GT(dense.activeFraction, 0.9);
    const auto hint =
        suggestBackgroundRange(store::readManifest(dir / "dense.volcast" / store::MANIFEST_FILE));
    ASSERT_TRUE(hint.has_value());
    EXPECT_GE(hint->below, -970.0);  // above all the air
    EXPECT_LT(hint->below, 40.0);    // below the ball
    EXPECT_NEAR(hint->inactiveFraction, double(air) / double(voxels), 1e-9);

    // Values up to -900 stored as -900: the air is inactive, the ball exact, and the manifest
    // records the range and its count.
    auto src = noisyAirBall();
    o.background = -900.0;
    o.backgroundRange = std::array<double, 2>{-std::numeric_limits<double>::infinity(), -900.0};
    const ConvertSummary sparse = convertToStore(*src, dir / "sparse.volcast", o);
    EXPECT_EQ(sparse.backgroundRangeVoxels, air);
    StoreReader r(dir / "sparse.volcast");
    const auto& m = r.manifest();
    EXPECT_EQ(m.levels[0].activeVoxels, ball);
    EXPECT_EQ(m.backgroundRangeVoxels, air);
    ASSERT_TRUE(m.backgroundRange.has_value());
    EXPECT_EQ((*m.backgroundRange)[1], -900.0);
    EXPECT_TRUE(std::isinf((*m.backgroundRange)[0]));
    EXPECT_EQ(m.valueRange, (std::array<double, 2>{-900, 40}));
    for (float v : r.readLevel(0, Channel::Density)) ASSERT_TRUE(v == -900.0f || v == 40.0f) << v;
    EXPECT_FALSE(suggestBackgroundRange(m).has_value());

    // A range needs a background value, one the source type can hold.
    auto usageError = [&](const ConvertOptions& bad) {
        auto again = noisyAirBall();
        try {
            convertToStore(*again, dir / "x.volcast", bad);
        } catch (const Error& e) {
            EXPECT_EQ(e.category(), ErrorCategory::Usage);
            return e.message();
        }
        return std::string("no error");
    };
    o.background.reset();
    EXPECT_THAT(usageError(o), testing::HasSubstr("needs a background value"));
    o.background = -900.5;
    EXPECT_THAT(usageError(o), testing::HasSubstr("is not a int16 value"));
    EXPECT_FALSE(std::filesystem::exists(dir / "x.volcast"));
}

TEST(Convert, ExistingOutputNeedsForce) {
    test::TempDir dir;
    auto a = testField();
    convertToStore(*a, dir / "s.volcast", ConvertOptions{});
    auto b = testField();
    EXPECT_THROW(convertToStore(*b, dir / "s.volcast", ConvertOptions{}), Error);
    ConvertOptions force;
    force.force = true;
    force.brickSize = 16;
    auto c = testField();
    convertToStore(*c, dir / "s.volcast", force);
    EXPECT_EQ(StoreReader(dir / "s.volcast").manifest().brickSize, 16);
    int entries = 0;
    for ([[maybe_unused]] const auto& e : std::filesystem::directory_iterator(dir.path())) ++entries;
    EXPECT_EQ(entries, 1);  // no temporary left beside it
}

TEST(Convert, AFailedChunkWriteIsAClearErrorAndLeavesNothing) {
    test::TempDir dir;
    auto src = testField();
    // A chunk write is refused part way, as on a full disk.
    const std::optional<Error> error = test::errorUnderFileSizeLimit(
        4096, [&] { convertToStore(*src, dir / "s.volcast", smallBricks(8, {2, 2, 1})); });
    ASSERT_TRUE(error) << "a refused write went unnoticed";
    EXPECT_EQ(error->category(), ErrorCategory::Io);
    EXPECT_THAT(error->message(), testing::HasSubstr(": cannot write ("));
    EXPECT_THAT(error->message(), testing::HasSubstr("File too large"));
    EXPECT_THAT(error->message(), testing::ContainsRegex("L0/.*\\.vdb"));
    EXPECT_TRUE(std::filesystem::is_empty(dir.path()));  // no partial store
}

namespace {
/// Writes @p values as a headerless little-endian raw file of type T.
template <typename T>
void writeRaw(const std::filesystem::path& p, const std::vector<T>& values) {
    std::ofstream out(p, std::ios::binary);
    out.write(reinterpret_cast<const char*>(values.data()),
              std::streamsize(values.size() * sizeof(T)));
}

template <typename T>
void roundTripOneDType(const test::TempDir& dir, DType dtype) {
    const std::array<int64_t, 3> dims{11, 9, 13};
    const size_t n = size_t(dims[0] * dims[1] * dims[2]);
    std::vector<T> values(n);
    for (size_t i = 0; i < n; ++i) {
        // Cover the type's extremes and plenty of background zeros.
        // float64 beyond float32's range becomes Inf and is refused (tested below).
        const double lo = std::is_same_v<T, double> ? -1e30 : double(std::numeric_limits<T>::lowest());
        const double hi = std::is_same_v<T, double> ? 1e30 : double(std::numeric_limits<T>::max());
        if (i % 5 == 0) values[i] = T(0);
        else if (i == 1) values[i] = T(lo);
        else if (i == 2) values[i] = T(hi);
        else values[i] = T(double(i % 97) * (hi - lo) / 97.0 / 4.0 + (lo < 0 ? lo / 8 : 0));
    }
    const std::string name = std::string("v_11x9x13_") + toString(dtype) + ".raw";
    writeRaw(dir / name, values);
    auto src = openRawFamily((dir / name).string(), RawOptions{});
    const auto store = dir / (name + ".volcast");
    convertToStore(*src, store, smallBricks(8, {1, 2, 1}));
    StoreReader r(store);
    const std::vector<float> density = r.readLevel(0, Channel::Density);
    ASSERT_EQ(density.size(), n);
    for (size_t i = 0; i < n; ++i)
        ASSERT_EQ(density[i], static_cast<float>(values[i])) << toString(dtype) << " voxel " << i;
    EXPECT_EQ(r.manifest().sourceDType, toString(dtype));
    EXPECT_EQ(r.manifest().densityExactInFloat, dtypeExactInFloat(dtype));
    EXPECT_EQ(r.manifest().valueRange[0], double(static_cast<float>(values[1])));
}
}  // namespace

TEST(BrickStore, RawRoundTripIsExactForEveryDType) {
    test::TempDir dir;
    roundTripOneDType<uint8_t>(dir, DType::UInt8);
    roundTripOneDType<int8_t>(dir, DType::Int8);
    roundTripOneDType<uint16_t>(dir, DType::UInt16);
    roundTripOneDType<int16_t>(dir, DType::Int16);
    roundTripOneDType<uint32_t>(dir, DType::UInt32);
    roundTripOneDType<int32_t>(dir, DType::Int32);
    roundTripOneDType<float>(dir, DType::Float32);
    roundTripOneDType<double>(dir, DType::Float64);
    // A float64 value beyond float32's range is not silently stored as Inf.
    writeRaw<double>(dir / "big_2x1x1_float64.raw", {1.0, -1e300});
    auto src = openRawFamily((dir / "big_2x1x1_float64.raw").string(), RawOptions{});
    try {
        convertToStore(*src, dir / "big.volcast", ConvertOptions{});
        FAIL() << "an out-of-range float64 was accepted";
    } catch (const Error& e) {
        EXPECT_THAT(e.message(), testing::HasSubstr("big_2x1x1_float64.raw"));
        EXPECT_THAT(e.message(), testing::HasSubstr("float32"));
    }
}

TEST(Convert, AdaptiveGradientIsItsEstimatorOnTheWholeGridWhateverTheLayout) {
    // The adaptive stencil reaches three planes beyond a slab: with 8-plane slabs (brick 8,
    // one brick per chunk) every slab boundary is crossed. The stored gradients must equal the
    // estimator run on the whole grid with the noise level the converter found and recorded,
    // and must not depend on the layout; level 1 uses sigma / sqrt(8).
    auto noisyField = [] {
        return synth::makeFunctionSource(
            {37, 29, 27}, {0.7, 1.1, 1.9}, DType::Float32,
            [](int64_t i, int64_t j, int64_t k) {
                // Deterministic pseudo-random noise of standard deviation ~2.
                uint64_t h = uint64_t(i * 73856093) ^ uint64_t(j * 19349663) ^ uint64_t(k * 83492791);
                h = (h ^ (h >> 13)) * 0x5bd1e995u;
                const double u = double(h % 100003) / 100003.0 - 0.5;
                return 100 + 40 * std::sin(0.3 * i) * std::cos(0.2 * j) + 3.0 * k + 6.93 * u;
            },
            "noisy-field");
    };
    test::TempDir dir;
    ConvertOptions a = smallBricks(8, {1, 1, 1}), b = smallBricks(16, {2, 2, 2});
    a.estimator = b.estimator = GradientEstimator::Adaptive;
    a.background.reset(), b.background.reset();
    convertToStore(*noisyField(), dir / "a.volcast", a);
    convertToStore(*noisyField(), dir / "b.volcast", b);
    StoreReader ra(dir / "a.volcast"), rb(dir / "b.volcast");
    const auto& m = ra.manifest();
    EXPECT_EQ(m.gradientEstimator, "adaptive");
    EXPECT_GT(m.gradientNoiseSigma, 1.0);  // uniform noise of width 6.93: sigma 2.0
    EXPECT_LT(m.gradientNoiseSigma, 3.0);
    EXPECT_EQ(m.gradientNoiseSigma, rb.manifest().gradientNoiseSigma);
    for (int l = 0; l < 2; ++l) {
        EXPECT_EQ(ra.readLevel(l, Channel::Gradient), rb.readLevel(l, Channel::Gradient)) << l;
        const auto d = ra.readLevel(l, Channel::Density);
        const auto g = ra.readLevel(l, Channel::Gradient);
        const auto& info = m.levels[size_t(l)];
        const std::array<int64_t, 3> dims = info.layout.dims;
        const std::array<double, 3> inv{1 / info.spacingMm[0], 1 / info.spacingMm[1],
                                        1 / info.spacingMm[2]};
        const double sigma = m.gradientNoiseSigma / std::pow(std::sqrt(8.0), l);
        auto fetch = [&](int64_t i, int64_t j, int64_t k) {
            return d[size_t(i + dims[0] * (j + dims[1] * k))];
        };
        size_t mismatches = 0;
        for (int64_t k = 0; k < dims[2]; ++k)
            for (int64_t j = 0; j < dims[1]; ++j)
                for (int64_t i = 0; i < dims[0]; ++i) {
                    const auto e = estimateGradient(GradientEstimator::Adaptive, fetch, i, j, k,
                                                    dims, inv, sigma);
                    const size_t v = 3 * size_t(i + dims[0] * (j + dims[1] * k));
                    for (int c = 0; c < 3; ++c) mismatches += g[v + size_t(c)] != e[size_t(c)];
                }
        EXPECT_EQ(mismatches, 0u) << "level " << l;
    }
}

TEST(MagnitudeHistogram, PercentilesAreWithinABinOfTheExactOnes) {
    // Values over six decades, a third of them zero: each percentile lies within one bin (1/8
    // octave, 9%) of the exact one, zeros give 0, and merging two halves changes nothing.
    std::vector<float> values;
    for (int i = 0; i < 30000; ++i)
        values.push_back(i % 3 == 0 ? 0.0f : float(1e-3 * std::pow(1e6, std::fmod(i * 0.6180339887, 1.0))));
    store::MagnitudeHistogram all, a, b;
    for (size_t i = 0; i < values.size(); ++i) {
        all.add(values[i]);
        (i % 2 ? a : b).add(values[i]);
    }
    a.merge(b);
    std::vector<float> sorted = values;
    std::sort(sorted.begin(), sorted.end());
    EXPECT_EQ(all.count(), int64_t(values.size()));
    EXPECT_EQ(a.percentiles(), all.percentiles());
    for (int p = 0; p <= 100; ++p) {
        const double exact = sorted[size_t(std::lround(p / 100.0 * double(sorted.size() - 1)))];
        const double got = all.percentile(p);
        if (exact == 0) EXPECT_EQ(got, 0.0) << p;
        else EXPECT_NEAR(got, exact, 0.09 * exact) << "percentile " << p;
    }
    EXPECT_EQ(store::MagnitudeHistogram().percentile(50), 0.0);
    // Monotonic; a negative zero counts as zero (the sign bit is ignored).
    const std::vector<double> q = all.percentiles();
    EXPECT_TRUE(std::is_sorted(q.begin(), q.end()));
    store::MagnitudeHistogram signs;
    signs.add(-0.0f);
    signs.add(4.0f);
    EXPECT_EQ(signs.count(), 2);
    EXPECT_EQ(signs.percentile(0), 0.0);
    EXPECT_NEAR(signs.percentile(100), 4.0, 0.09 * 4);
}

TEST(BrickStore, ValuePercentilesComeFromTheHistogram) {
    // Four equal bins over [0, 8]: counts 1, 0, 2, 1, the values of ranks 0..3 taken as spread
    // evenly over their bins (rank 0 from 0, ranks 1 and 2 from 4 and 5, rank 3 from 6).
    store::Histogram h{0, 8, {1, 0, 2, 1}};
    const std::vector<double> q = store::percentiles(h);
    ASSERT_EQ(q.size(), 101u);
    EXPECT_DOUBLE_EQ(q[0], 0);
    EXPECT_DOUBLE_EQ(q[50], 4.5);  // rank 1.5: half way between ranks 1 (at 4) and 2 (at 5)
    EXPECT_DOUBLE_EQ(q[100], 6);            // rank 3: the start of the last bin
    EXPECT_TRUE(std::is_sorted(q.begin(), q.end()));
    EXPECT_EQ(store::percentiles(store::Histogram{0, 1, {0, 0}}), std::vector<double>(101, 0.0));
}

TEST(BrickStore, ManifestRecordsGradientMagnitudePercentilesOfEveryLevel) {
    test::TempDir dir;
    auto src = testField();
    convertToStore(*src, dir / "s.volcast", smallBricks(8, {2, 2, 1}));
    StoreReader reader(dir / "s.volcast");
    const auto& m = reader.manifest();
    for (size_t l = 0; l < m.levels.size(); ++l) {
        const auto& q = m.levels[l].gradientMagnitudePercentiles;
        ASSERT_EQ(q.size(), 101u) << "level " << l;
        // The exact median over the voxels that are not background (density 0 here).
        const auto density = reader.readLevel(int(l), Channel::Density);
        const auto magnitude = reader.readLevel(int(l), Channel::GradientMagnitude);
        std::vector<float> g;
        for (size_t i = 0; i < density.size(); ++i)
            if (density[i] != 0.0f) g.push_back(magnitude[i]);
        std::sort(g.begin(), g.end());
        const double exact = g[(g.size() - 1) / 2];
        EXPECT_NEAR(m.levels[l].gradientMagnitudeMedian(), exact, 0.09 * exact) << "level " << l;
        EXPECT_LE(q.back(), m.levels[l].gradientMagnitudeRange[1] * 1.09);
    }
}
