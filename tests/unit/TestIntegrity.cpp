// Store integrity: damaged, truncated, missing and unlisted files are clear errors naming the
// file, before any byte of them is parsed; volcast's verify finds every one.
#include "TestSupport.h"

#include "converters/Convert.h"
#include "core/Error.h"
#include "store/StoreReader.h"
#include "store/Verify.h"
#include "synth/Phantom.h"

#include <gmock/gmock.h>
#include <nlohmann/json.hpp>

#include <cmath>

using namespace volcast;
using store::Channel;
using store::Index3;
using store::StoreReader;
using testing::HasSubstr;
namespace fs = std::filesystem;

namespace {

/// A 48^3 smooth ball in 27 bricks of 16, four to a chunk file (with gradients).
fs::path makeStore(const test::TempDir& dir, int formatVersion = store::FORMAT_VERSION) {
    auto src = synth::makeFunctionSource(
        {48, 48, 48}, {0.8, 0.8, 1.6}, DType::Float32,
        [](int64_t i, int64_t j, int64_t k) {
            const double r = std::hypot(i - 24.0, j - 24.0, k - 24.0);
            return r < 20 ? 500 + 10 * std::sin(0.4 * i + 0.3 * j) : 0.0;
        },
        "ball");
    ConvertOptions o;
    o.brickSize = 16;
    o.chunkBricks = {2, 2, 1};
    o.storeGradient = true;
    o.formatVersion = formatVersion;
    const fs::path out = dir / "s.volcast";
    convertToStore(*src, out, o);
    return out;
}

/// The non-empty bricks of level 0 that chunk @p chunk holds.
std::vector<Index3> bricksOf(const StoreReader& r, const Index3& chunk) {
    std::vector<Index3> bricks;
    const auto& m = r.manifest();
    const auto& layout = m.levels[0].layout;
    for (int64_t z = 0; z < layout.bricks[2]; ++z)
        for (int64_t y = 0; y < layout.bricks[1]; ++y)
            for (int64_t x = 0; x < layout.bricks[0]; ++x) {
                const Index3 b{x, y, z};
                if (store::chunkOf(b, m.chunkBricks) == chunk && !r.brickSummary(0, b).empty)
                    bricks.push_back(b);
            }
    return bricks;
}

/// The error that reading every brick of @p bricks (density and gradient) through a fresh
/// reader gives, if any.
std::optional<Error> readError(const fs::path& store, const std::vector<Index3>& bricks) {
    try {
        StoreReader r(store);
        std::vector<float> out;
        for (const Index3& b : bricks) {
            r.readBrick(0, Channel::Density, b, out);
            r.readBrick(0, Channel::Gradient, b, out);
        }
    } catch (const Error& e) {
        return e;
    }
    return std::nullopt;
}

}  // namespace

TEST(StoreIntegrity, EveryDamagedChunkIsAClearErrorNamingItNeverAnImage) {
    test::TempDir dir;
    const fs::path s = makeStore(dir);
    const Index3 chunk{0, 0, 1};  // the middle layer: four full bricks
    const std::string rel = store::chunkPath(0, chunk);
    std::vector<Index3> bricks = bricksOf(StoreReader(s), chunk);
    ASSERT_EQ(bricks.size(), 4u);
    ASSERT_FALSE(readError(s, bricks));
    const std::string good = test::fileBytes(s / rel);
    std::mt19937 rng(11);
    int damaged = 0;
    for (int i = 0; i < 60; ++i) {
        std::string bytes = good;
        if (i % 10 == 9)
            bytes += std::string(1 + i, '\0');  // extended, as by a copy that overran
        else
            test::damage(bytes, rng, bytes.size());
        if (bytes == good) continue;  // a zeroed span of zeros
        ++damaged;
        test::writeBytes(s / rel, bytes);
        const auto e = readError(s, bricks);
        ASSERT_TRUE(e.has_value()) << "damage " << i << " was read as voxels";
        EXPECT_EQ(e->category(), ErrorCategory::Format) << e->message();
        EXPECT_THAT(e->message(), HasSubstr(rel));
        EXPECT_THAT(e->message(), HasSubstr("brick"));
        const auto report = store::verifyStore(s);
        ASSERT_EQ(report.problems.size(), 1u) << i;
        EXPECT_THAT(report.problems[0], HasSubstr(rel));
    }
    EXPECT_GT(damaged, 50);
    test::writeBytes(s / rel, good);
    EXPECT_FALSE(readError(s, bricks));
}

TEST(StoreIntegrity, ADamagedOrTruncatedSummaryIsAClearErrorAtOnce) {
    test::TempDir dir;
    const fs::path s = makeStore(dir);
    const fs::path summary = s / store::SUMMARY_FILE;
    const std::string good = test::fileBytes(summary);
    std::mt19937 rng(5);
    for (int i = 0; i < 20; ++i) {
        std::string bytes = good;
        if (i < 4)
            bytes.resize(size_t(i) * 300);  // truncated: the length read would run past the end
        else
            test::damage(bytes, rng, bytes.size());
        if (bytes == good) continue;
        test::writeBytes(summary, bytes);
        try {
            StoreReader r(s);
            FAIL() << "damage " << i << " of the summary was read";
        } catch (const Error& e) {
            EXPECT_EQ(e.category(), ErrorCategory::Format);
            EXPECT_THAT(e.message(), HasSubstr(store::SUMMARY_FILE));
        }
    }
}

TEST(StoreIntegrity, TheManifestMustListEveryFileOnce) {
    test::TempDir dir;
    const fs::path s = makeStore(dir);
    const fs::path manifest = s / store::MANIFEST_FILE;
    const auto good = nlohmann::json::parse(test::fileBytes(manifest));
    const std::string chunk = store::chunkPath(0, {0, 0, 1});
    auto expectError = [&](nlohmann::json j, const std::string& what) {
        test::writeBytes(manifest, j.dump());
        try {
            StoreReader r(s);
            FAIL() << "accepted a manifest whose files table " << what;
        } catch (const Error& e) {
            EXPECT_EQ(e.category(), ErrorCategory::Format);
            EXPECT_THAT(e.message(), HasSubstr("manifest.json"));
            EXPECT_THAT(e.message(), HasSubstr("files"));
        }
    };
    auto j = good;
    j["files"].erase(chunk);
    expectError(j, "lacks a chunk");
    j = good;
    j["files"]["L0/c_9_9_9.vdb"] = j["files"][chunk];
    expectError(j, "lists an extra file");
    j = good;
    j["files"][chunk]["xxh3"] = "not-a-checksum";
    expectError(j, "has a bad checksum");
    j = good;
    j.erase("files");
    expectError(j, "is missing");
}

TEST(StoreIntegrity, VerifyPassesAGoodStoreAndNamesEveryDamagedFile) {
    test::TempDir dir;
    const fs::path s = makeStore(dir);
    const StoreReader reader(s);
    const auto& m = reader.manifest();
    int64_t bytes = 0;
    for (const auto& [rel, d] : m.files) bytes += d.bytes;
    auto report = store::verifyStore(s);
    EXPECT_TRUE(report.ok()) << testing::PrintToString(report.problems);
    EXPECT_EQ(report.formatVersion, store::FORMAT_VERSION);
    EXPECT_EQ(report.filesChecked, int64_t(m.files.size()));
    EXPECT_EQ(report.bytesChecked, bytes);
    EXPECT_TRUE(report.notes.empty());

    // One chunk damaged, one missing, a stray file beside them.
    std::vector<std::string> chunks;
    for (const auto& l : m.levels)
        for (const Index3& c : l.chunkFiles) chunks.push_back(store::chunkPath(l.layout.level, c));
    ASSERT_GE(chunks.size(), 3u);
    std::string b = test::fileBytes(s / chunks[0]);
    b[b.size() / 2] = char(b[b.size() / 2] ^ 0x10);
    test::writeBytes(s / chunks[0], b);
    fs::remove(s / chunks[1]);
    test::writeBytes(s / "L0" / "notes.txt", "mine");
    report = store::verifyStore(s);
    ASSERT_EQ(report.problems.size(), 2u) << testing::PrintToString(report.problems);
    std::string all;
    for (const auto& p : report.problems) all += p + "\n";
    EXPECT_THAT(all, HasSubstr(chunks[0] + ": damaged (checksum"));
    EXPECT_THAT(all, HasSubstr(chunks[1] + ": missing"));
    ASSERT_EQ(report.notes.size(), 1u);
    EXPECT_THAT(report.notes[0], HasSubstr("notes.txt"));
}

TEST(StoreIntegrity, Format1StoresReadWithoutChecksumsAndDamageNeverAborts) {
    test::TempDir dir;
    const fs::path s = makeStore(dir, 1);
    const auto report = store::verifyStore(s);
    EXPECT_TRUE(report.ok()) << testing::PrintToString(report.problems);
    ASSERT_EQ(report.notes.size(), 1u);
    EXPECT_THAT(report.notes[0], HasSubstr("no checksums"));
    const Index3 chunk{0, 0, 1};
    const std::string rel = store::chunkPath(0, chunk);
    const std::vector<Index3> bricks = bricksOf(StoreReader(s), chunk);
    const std::string good = test::fileBytes(s / rel);
    std::mt19937 rng(3);
    int errors = 0;
    for (int i = 0; i < 40; ++i) {  // each read gives voxels or a clear error, never an abort
        std::string bytes = good;
        test::damage(bytes, rng, bytes.size());
        test::writeBytes(s / rel, bytes);
        if (const auto e = readError(s, bricks)) {
            EXPECT_THAT(e->message(), HasSubstr(rel));
            ++errors;
        }
    }
    EXPECT_GT(errors, 0);
}

TEST(StoreIntegrity, AManifestWhoseDimsOverflowIsRefused) {
    // 2^22 x 2^22 x 2^20 voxels wrap a 64-bit count to 0; readLevel would then write past an
    // empty buffer. The converter's own limit, 2^48 voxels, holds for manifests too.
    test::TempDir dir;
    const fs::path s = makeStore(dir);
    auto j = nlohmann::json::parse(test::fileBytes(s / store::MANIFEST_FILE));
    j["dims"] = {int64_t(1) << 22, int64_t(1) << 22, int64_t(1) << 20};
    test::writeBytes(s / store::MANIFEST_FILE, j.dump());
    try {
        StoreReader r(s);
        FAIL() << "accepted 2^64 voxels";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Format);
        EXPECT_THAT(e.message(), HasSubstr("exceed 2^48 voxels"));
    }
}
