// `mpirun -n N volcast convert` (builds with VOLCAST_MPI): the store a split conversion writes is
// the single process's, and a rank that fails stops the run and leaves nothing.
#include "TestSupport.h"

#include "store/StoreReader.h"

#include <gmock/gmock.h>
#include <zlib.h>

#include <nlohmann/json.hpp>

#include <cmath>
#include <cstring>
#include <fstream>
#include <random>

using namespace volcast;
using testing::HasSubstr;
namespace fs = std::filesystem;

namespace {

using test::q;

/// `volcast convert ARGS` on @p ranks ranks of one machine (more ranks than cores allowed).
test::CommandResult mpiConvert(int ranks, const std::string& args) {
    return test::shellCommand(std::string(VOLCAST_MPIEXEC) +
                              " --oversubscribe --allow-run-as-root -n " + std::to_string(ranks) +
                              " " + VOLCAST_BINARY + " convert " + args);
}

/// The manifest as JSON without the files' checksums: a chunk file's bytes include a random
/// UUID, so two conversions of the same input never share them (sizes still agree).
nlohmann::json manifestWithoutChecksums(const store::StoreManifest& m) {
    nlohmann::json j = nlohmann::json::parse(store::manifestJson(m, true));
    for (auto& [name, file] : j.at("files").items()) file.erase("xxh3");
    return j;
}

/// Bitwise equality of two float arrays (NaN-safe), with the first differing index.
void expectSameVoxels(const std::vector<float>& a, const std::vector<float>& b,
                      const std::string& what) {
    ASSERT_EQ(a.size(), b.size()) << what;
    for (size_t i = 0; i < a.size(); ++i)
        if (std::memcmp(&a[i], &b[i], sizeof(float)) != 0) {
            ADD_FAILURE() << what << ": voxel " << i << " is " << b[i] << ", not " << a[i];
            return;
        }
}

/// Same manifest (but for the checksums) and the same voxels of every channel of every level.
void expectSameStore(const fs::path& expected, const fs::path& actual) {
    store::StoreReader a(expected), b(actual);
    EXPECT_EQ(manifestWithoutChecksums(a.manifest()), manifestWithoutChecksums(b.manifest()));
    for (size_t l = 0; l < a.manifest().levels.size(); ++l)
        for (store::Channel c : a.manifest().channels)
            expectSameVoxels(a.readLevel(int(l), c), b.readLevel(int(l), c),
                             "level " + std::to_string(l) + " " + store::channelName(c));
}

/// Converts @p input with @p options in one process and on each count of @p rankCounts: the
/// same store.
void expectSplitEqualsSingle(const std::string& input, const std::string& options,
                             std::initializer_list<int> rankCounts = {2, 3}) {
    test::TempDir dir;
    const test::CommandResult one = test::volcastCommand("convert " + input + " " + options +
                                                         " -q -o " + q(dir / "single.volcast"));
    ASSERT_EQ(one.exitCode, 0) << one.output;
    for (int ranks : rankCounts) {
        const fs::path out = dir / (std::to_string(ranks) + "-ranks.volcast");
        const test::CommandResult r =
            mpiConvert(ranks, input + " " + options + " --json -o " + q(out));
        ASSERT_EQ(r.exitCode, 0) << r.output;
        SCOPED_TRACE(std::to_string(ranks) + " ranks");
        expectSameStore(dir / "single.volcast", out);
        // Each rank's share is reported: every chunk of every level was built once, every plane
        // of level 0 and of each level below another was read at least once.
        const nlohmann::json j = nlohmann::json::parse(r.output.substr(r.output.find('{')));
        ASSERT_EQ(j.at("ranks").size(), size_t(ranks));
        int64_t chunks = 0, planes = 0;
        for (const auto& rank : j.at("ranks")) {
            EXPECT_GT(rank.at("bytesWritten").get<int64_t>(), 0);
            chunks += rank.at("chunks").get<int64_t>();
            planes += rank.at("planesRead").get<int64_t>();
        }
        const std::vector<store::LevelInfo> levels = store::StoreReader(out).manifest().levels;
        int64_t allChunks = 0, allPlanes = levels[0].layout.dims[2];
        for (size_t l = 0; l < levels.size(); ++l) {
            const store::Index3& c = levels[l].layout.chunks;
            allChunks += c[0] * c[1] * c[2];
            if (l + 1 < levels.size()) allPlanes += levels[l].layout.dims[2];
        }
        EXPECT_EQ(chunks, allChunks);
        EXPECT_GE(planes, allPlanes);
    }
}

/// Writes @p planes planes of 16 x 16 uint16 as gzip'd files slice00.raw.gz, ... and a NRRD
/// header naming them; returns the header's path.
fs::path writeGzipSlices(const fs::path& dir, int planes) {
    std::mt19937 rng(7);
    for (int k = 0; k < planes; ++k) {
        std::vector<uint16_t> px(16 * 16);
        for (size_t i = 0; i < px.size(); ++i) px[i] = uint16_t(100 * k + i + rng() % 5);
        char name[32];
        std::snprintf(name, sizeof name, "slice%02d.raw.gz", k);
        gzFile f = gzopen((dir / name).c_str(), "wb");
        gzwrite(f, px.data(), unsigned(px.size() * 2));
        gzclose(f);
    }
    const fs::path header = dir / "slices.nhdr";
    std::ofstream(header) << "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 16 16 " << planes
                          << "\nendian: little\nencoding: gzip\nspacings: 0.5 0.5 1.2\n"
                          << "data file: slice%02d.raw.gz 0 " << planes - 1 << " 1\n";
    return header;
}

}  // namespace

TEST(MpiConvert, SyntheticVolumeIsTheSingleProcessStore) {
    // 64^3 in 8^3 bricks: level 0 has 2 x 2 x 8 chunks, so 3 ranks split slabs between them;
    // one rank runs the split path alone (every level read back from the one below).
    expectSplitEqualsSingle("synthetic:shepp-logan:64", "--brick-size 8", {1, 2, 3});
}

TEST(MpiConvert, RawScanIsTheSingleProcessStore) {
    VOLCAST_REQUIRE_DATA("raw_ct_headsq_vtk");
    expectSplitEqualsSingle(q(test::dataDir() / "raw_ct_headsq_vtk/headsq/quarter.nhdr"),
                            "--brick-size 8 --chunk-bricks 2,2,1");
}

TEST(MpiConvert, FloatVolumeWithAdaptiveGradientsIsTheSingleProcessStore) {
    // float32 needs the range pass, the adaptive estimator rank 0's noise pass and 3-plane
    // halos; odd sizes replicate faces in every pyramid level; gradients are stored.
    test::TempDir dir;
    const int64_t nx = 37, ny = 29, nz = 45;
    std::vector<float> v(size_t(nx * ny * nz));
    std::mt19937 rng(3);
    std::normal_distribution<float> noise(0.0f, 4.0f);
    for (int64_t k = 0; k < nz; ++k)
        for (int64_t j = 0; j < ny; ++j)
            for (int64_t i = 0; i < nx; ++i)
                v[size_t((k * ny + j) * nx + i)] =
                    100.0f * std::sin(0.2f * float(i)) * std::cos(0.15f * float(j + k)) +
                    noise(rng);
    std::ofstream(dir / "v.raw", std::ios::binary)
        .write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * 4));
    expectSplitEqualsSingle(q(dir / "v.raw"),
                            "--dims 37x29x45 --dtype float32 --spacing 0.7,0.7,1.9 "
                            "--gradient adaptive --store-gradient --background none "
                            "--brick-size 8 --chunk-bricks 2,1,1");
}

TEST(MpiConvert, FloatVolumeWithNansAndABackgroundRangeIsTheSingleProcessStore) {
    // The replaced voxels are counted once each, halos or not.
    test::TempDir dir;
    const int64_t n = 40;
    std::vector<float> v(size_t(n * n * n));
    for (size_t i = 0; i < v.size(); ++i) v[i] = float(int64_t(i * 7919 % 4001) - 2000) * 0.25f;
    for (size_t i = 5; i < v.size(); i += 997) v[i] = std::nanf("");
    std::ofstream(dir / "v.raw", std::ios::binary)
        .write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * 4));
    expectSplitEqualsSingle(q(dir / "v.raw"),
                            "--dims 40x40x40 --dtype float32 --nan background --background 0 "
                            "--background-range -1000,-100 --brick-size 8 --chunk-bricks 2,2,1");
}

TEST(MpiConvert, OneGzipFileIsTheSingleProcessStore) {
    // Ranks after the first decompress the file from its start and drop the planes before
    // their own.
    test::TempDir dir;
    std::vector<uint16_t> v(20 * 18 * 30);
    for (size_t i = 0; i < v.size(); ++i) v[i] = uint16_t(i * 31 % 3000);
    gzFile f = gzopen((dir / "v.raw.gz").c_str(), "wb");
    gzwrite(f, v.data(), unsigned(v.size() * 2));
    gzclose(f);
    expectSplitEqualsSingle(q(dir / "v.raw.gz"),
                            "--dims 20x18x30 --dtype uint16 --brick-size 8 --chunk-bricks 1,1,1");
}

TEST(MpiConvert, DicomSeriesIsTheSingleProcessStore) {
    VOLCAST_REQUIRE_DATA("mr_acr_phantom_siemens");
    expectSplitEqualsSingle(q(test::dataDir() / "mr_acr_phantom_siemens/dicom"), "--brick-size 8");
}

TEST(MpiConvert, GzipSlicesAreTheSingleProcessStore) {
    test::TempDir dir;
    expectSplitEqualsSingle(q(writeGzipSlices(dir.path(), 24)),
                            "--brick-size 8 --chunk-bricks 1,1,1");
}

TEST(MpiConvert, ARankThatCannotReadItsSliceFailsTheRunAndLeavesNothing) {
    // 24 planes in slabs of 8: rank 2 of 3 holds the last slab, and only it reads the last
    // slice (the others' halos end at plane 16), whose gzip stream is cut short.
    test::TempDir dir;
    const fs::path header = writeGzipSlices(dir.path(), 24);
    const fs::path last = dir / "slice23.raw.gz";
    fs::resize_file(last, fs::file_size(last) / 2);
    const test::CommandResult r = mpiConvert(
        3, q(header) + " --brick-size 8 --chunk-bricks 1,1,1 -o " + q(dir / "s.volcast"));
    EXPECT_NE(r.exitCode, 0);
    EXPECT_THAT(r.output, HasSubstr("rank 2 of 3: "));
    EXPECT_THAT(r.output, HasSubstr("slice23.raw.gz"));
    // No store, no partial folder, no stray chunk file.
    for (const auto& e : fs::directory_iterator(dir.path()))
        EXPECT_THAT(e.path().filename().string(), testing::StartsWith("slice")) << r.output;
}
