// volcast convert/info/export end to end through the binary: real data, bad input, memory.
#include "TestSupport.h"

#include "store/StoreReader.h"

#include <gmock/gmock.h>

#include <nlohmann/json.hpp>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sys/resource.h>
#include <sys/wait.h>

using namespace volcast;
using testing::HasSubstr;
namespace fs = std::filesystem;

namespace {

using test::CommandResult;
using test::q;
using test::volcastCommand;

void writeBytes(const fs::path& p, size_t n, unsigned char value = 7) {
    std::ofstream out(p, std::ios::binary);
    std::vector<char> bytes(n, char(value));
    out.write(bytes.data(), std::streamsize(n));
}

/// Files in @p dir other than the inputs the test put there.
std::vector<std::string> outputsIn(const fs::path& dir, const std::vector<std::string>& inputs) {
    std::vector<std::string> out;
    for (const auto& e : fs::directory_iterator(dir)) {
        const std::string name = e.path().filename().string();
        if (std::find(inputs.begin(), inputs.end(), name) == inputs.end()) out.push_back(name);
    }
    return out;
}

}  // namespace

TEST(ConvertCli, BadInputsGiveClearErrorsAndWriteNothing) {
    test::TempDir dir;
    writeBytes(dir / "small.raw", 1000);
    writeBytes(dir / "vol_10x10x10_uint8.raw", 1000);
    std::ofstream(dir / "nan.raw", std::ios::binary).write("\0\0\xc0\x7f\0\0\x80\x3f", 8);
    const std::vector<std::string> inputs{"small.raw", "vol_10x10x10_uint8.raw", "nan.raw"};
    struct Case {
        std::string args;
        std::vector<std::string> expect;  // substrings of the message
    };
    const auto out = q(dir / "out.volcast");
    const Case cases[] = {
        {q(dir / "small.raw") + " --dims 10x10x11 --dtype uint8 -o " + out,
         {"small.raw", "truncated"}},
        {q(dir / "small.raw") + " --dims 10x10x9 --dtype uint8 -o " + out,
         {"small.raw", "trailing"}},
        {q(dir / "small.raw") + " --dims 10x0x10 --dtype uint8 -o " + out, {"small.raw"}},
        {q(dir / "small.raw") + " --dims 4000000x4000000x4000000 --dtype uint8 -o " + out,
         {"small.raw"}},
        {q(dir / "small.raw") + " --dims 10x10x10 --dtype uint9 -o " + out, {"uint9"}},
        {q(dir / "missing.raw") + " --dims 10x10x10 --dtype uint8 -o " + out, {"missing.raw"}},
        {q(dir / "nan.raw") + " --dims 2x1x1 --dtype float32 -o " + out,
         {"nan.raw", "(0, 0, 0)", "--nan"}},
        {q(dir / "vol_10x10x10_uint8.raw") + " -o " + q(dir / "no/such/folder/out.volcast"),
         {"does not exist"}},
        {q(dir / "vol_10x10x10_uint8.raw") + " -o " + out + " --brick-size 12",
         {"--brick-size"}},
    };
    for (const Case& c : cases) {
        const CommandResult r = volcastCommand("convert " + c.args);
        EXPECT_NE(r.exitCode, 0) << c.args;
        EXPECT_THAT(r.output, HasSubstr("error")) << c.args;
        for (const auto& e : c.expect) EXPECT_THAT(r.output, HasSubstr(e)) << c.args;
        EXPECT_THAT(outputsIn(dir.path(), inputs), testing::IsEmpty()) << c.args;
    }
    // An existing output is refused without --force and left as it was.
    fs::create_directory(dir / "out.volcast");
    std::ofstream(dir / "out.volcast" / "keep") << "x";
    const CommandResult r = volcastCommand("convert " + q(dir / "vol_10x10x10_uint8.raw") + " -o " + out);
    EXPECT_NE(r.exitCode, 0);
    EXPECT_THAT(r.output, HasSubstr("--force"));
    EXPECT_TRUE(fs::exists(dir / "out.volcast" / "keep"));
}

TEST(ConvertCli, SciVisNameConvertsAndInfoReportsIt) {
    test::TempDir dir;
    writeBytes(dir / "vol_10x12x14_uint8.raw", 10 * 12 * 14, 9);
    const CommandResult r = volcastCommand("convert " + q(dir / "vol_10x12x14_uint8.raw") + " -o " +
                                 q(dir / "v.volcast") + " -q --background none");
    ASSERT_EQ(r.exitCode, 0) << r.output;
    const CommandResult info = volcastCommand("info " + q(dir / "v.volcast") + " --json");
    ASSERT_EQ(info.exitCode, 0) << info.output;
    const auto j = nlohmann::json::parse(info.output);
    EXPECT_EQ(j["dims"], (std::vector<int>{10, 12, 14}));
    EXPECT_EQ(j["valueRange"], (std::vector<double>{9, 9}));
    EXPECT_EQ(j["levels"][0]["activeVoxels"], 10 * 12 * 14);
    EXPECT_EQ(j["sourceDType"], "uint8");
}

TEST(ConvertCli, RealRawFamilyDataConverts) {
    VOLCAST_REQUIRE_DATA("raw_mr_head_vtk");
    VOLCAST_REQUIRE_DATA("raw_ct_headsq_vtk");
    VOLCAST_REQUIRE_DATA("raw_ct_chest_lidc2_vtkjs");
    VOLCAST_REQUIRE_DATA("raw_frogtissue_labels_vtk");
    test::TempDir dir;
    const fs::path data = test::dataDir();
    struct Case {
        std::string args;
        std::array<int64_t, 3> dims;
        std::array<double, 3> spacing;
        std::array<double, 2> range;
    };
    const Case cases[] = {
        {q(data / "raw_mr_head_vtk/HeadMRVolume.mhd"), {48, 62, 42}, {4, 4, 4}, {0, 255}},
        {q(data / "raw_frogtissue_labels_vtk/frogtissue.mhd"), {500, 470, 136}, {1, 1, 1.5},
         {0, 29}},
        {q(data / "raw_ct_headsq_vtk/headsq/quarter.nhdr"), {64, 64, 93}, {3.2, 3.2, 1.5},
         {0, 3926}},
        {q(data / "raw_ct_headsq_vtk/headsq/quarter.%d") +
             " --dims 64x64 --dtype uint16 --spacing 3.2,3.2,1.5",
         {64, 64, 93}, {3.2, 3.2, 1.5}, {0, 3926}},
        {q(data / "raw_ct_chest_lidc2_vtkjs/LIDC2.vti/data/b1ad142a1ebc80f957fcdc329e876d51.gz") +
             " --dims 256x256x133 --dtype uint8 --spacing 1.40625,1.40625,2.5",
         {256, 256, 133}, {1.40625, 1.40625, 2.5}, {0, 255}},
    };
    int n = 0;
    for (const Case& c : cases) {
        const fs::path store = dir / ("s" + std::to_string(n++) + ".volcast");
        const CommandResult r = volcastCommand("convert " + c.args + " -o " + q(store) + " -q");
        ASSERT_EQ(r.exitCode, 0) << c.args << "\n" << r.output;
        store::StoreReader reader(store);
        const auto& m = reader.manifest();
        EXPECT_EQ(m.dims, c.dims) << c.args;
        for (int a = 0; a < 3; ++a) EXPECT_DOUBLE_EQ(m.spacingMm[size_t(a)], c.spacing[size_t(a)]);
        EXPECT_EQ(m.valueRange, c.range) << c.args;
        EXPECT_GT(m.levels.size(), 1u);
        // The source's file name, not its path (paths carry user and project names).
        EXPECT_EQ(m.source.find('/'), std::string::npos) << m.source;
        if (n == 1) {
            EXPECT_EQ(m.source, "HeadMRVolume.mhd");
        }
    }
}

TEST(ConvertCli, MemoryIsBoundedByTheChunkSlabNotTheScan) {
#if defined(__SANITIZE_ADDRESS__)
    GTEST_SKIP() << "peak RSS is not meaningful under AddressSanitizer (shadow memory, "
                    "quarantine); the release and ci presets run this test";
#endif
    // 384 x 384 x 320 uint16 (90 MiB on disk, 180 MiB as float, 360 MiB with the gradient
    // magnitude). With 16^3 bricks in chunks of 2x2x1, level 0 holds 18 planes (10 MiB as
    // float), the reader 16 more, plus the small brick buffers of the chunks in flight; the
    // bound leaves room for the process itself (OpenVDB, TBB) but not for a volume copy.
    test::TempDir dir;
    const int64_t nx = 384, ny = 384, nz = 320;
    {
        std::ofstream out(dir / "big.raw", std::ios::binary);
        std::vector<uint16_t> plane(size_t(nx * ny));
        for (int64_t z = 0; z < nz; ++z) {
            for (int64_t i = 0; i < nx * ny; ++i)
                plane[size_t(i)] = uint16_t((i * 31 + z * 17) % 4000 + 1);
            out.write(reinterpret_cast<const char*>(plane.data()), std::streamsize(plane.size() * 2));
        }
    }
    // The peak of a tiny conversion is the process's own footprint (shared libraries,
    // OpenVDB, TBB and Vulkan loaded): the big one may only add the slab.
    auto peakMiB = [&](const std::string& in, const std::string& dims, const std::string& out) {
        return test::volcastPeakRssMiB({"convert", in, "--dims", dims, "--dtype", "uint16",
                                        "--brick-size", "16", "--chunk-bricks", "2,2,1", "-q",
                                        "-o", out});
    };
    {
        std::ofstream tiny(dir / "tiny.raw", std::ios::binary);
        std::vector<uint16_t> v(16 * 16 * 16, 7);
        tiny.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * 2));
    }
    const double base = peakMiB((dir / "tiny.raw").string(), "16x16x16", (dir / "tiny.volcast").string());
    const double big = peakMiB((dir / "big.raw").string(), "384x384x320", (dir / "big.volcast").string());
    std::printf("peak RSS converting 384x384x320 uint16: %.1f MiB (16^3: %.1f MiB)\n", big, base);
    // Measured: +28 MiB over the footprint; a float copy of the volume alone is 180 MiB.
    EXPECT_LT(big - base, /*boundMiB=*/64.0);
}

TEST(ConvertCli, PlanesTooLargeForTheBudgetAreRefusedBeforeTheyAreAllocated) {
    // A valid file whose planes cannot fit: 65536 x 65536 x 2 uint8 (8 GiB, sparse) makes
    // planes of 16 GiB as float, of which the pipeline holds dozens. The conversion must say
    // so before it allocates one, whatever the machine.
    test::TempDir dir;
    { std::ofstream(dir / "wide.raw", std::ios::binary).put('\0'); }
    fs::resize_file(dir / "wide.raw", uintmax_t(65536) * 65536 * 2);
    const std::vector<std::string> inputs{"wide.raw", "small.raw"};
    const std::string wide =
        q(dir / "wide.raw") + " --dims 65536x65536x2 --dtype uint8 -o " + q(dir / "wide.volcast");
    const CommandResult r = volcastCommand("convert " + wide);
    EXPECT_NE(r.exitCode, 0);
    EXPECT_THAT(r.output, HasSubstr("wide.raw: planes of 65536 x 65536 voxels take 16.0 GiB each"));
    EXPECT_THAT(r.output, HasSubstr("(--host-budget)"));
    const ChildRun run = runMeasured(
        VOLCAST_BINARY, {"convert", (dir / "wide.raw").string(), "--dims", "65536x65536x2",
                         "--dtype", "uint8", "-o", (dir / "w2.volcast").string()});
    EXPECT_FALSE(run.succeeded());
    EXPECT_LT(run.peakRssBytes, int64_t(256) << 20);

    // The budget sizes the reader's queue: 256 x 256 planes of 256 KiB in 13 MiB leave a queue
    // of a few planes, and the store is the same; 4 MiB cannot hold the slab.
    writeBytes(dir / "small.raw", 256 * 256 * 40, 9);
    const std::string small = q(dir / "small.raw") + " --dims 256x256x40 --dtype uint8 -q";
    ASSERT_EQ(volcastCommand("convert " + small + " -o " + q(dir / "a.volcast")).exitCode, 0);
    const CommandResult tight =
        volcastCommand("convert " + small + " --host-budget 13MiB -o " + q(dir / "b.volcast"));
    ASSERT_EQ(tight.exitCode, 0) << tight.output;
    const store::StoreReader a(dir / "a.volcast"), b(dir / "b.volcast");
    EXPECT_EQ(a.manifest().histogram.counts, b.manifest().histogram.counts);
    EXPECT_EQ(a.manifest().levels[0].activeVoxels, b.manifest().levels[0].activeVoxels);
    const CommandResult none =
        volcastCommand("convert " + small + " --host-budget 4MiB -o " + q(dir / "c.volcast"));
    EXPECT_NE(none.exitCode, 0);
    EXPECT_THAT(none.output, HasSubstr("more than the budget of 4.0 MiB"));
    EXPECT_FALSE(fs::exists(dir / "c.volcast"));
}

TEST(ConvertCli, ExportWritesOneVdbThatOpenVdbToolsRead) {
    test::TempDir dir;
    const CommandResult c = volcastCommand(
        "convert synthetic:shepp-logan:40 --store-gradient -q -o " + q(dir / "p.volcast"));
    ASSERT_EQ(c.exitCode, 0) << c.output;
    const CommandResult e =
        volcastCommand("export " + q(dir / "p.volcast") + " -o " + q(dir / "p.vdb"));
    ASSERT_EQ(e.exitCode, 0) << e.output;
    store::StoreReader reader(dir / "p.volcast");
    const int64_t active = reader.manifest().levels[0].activeVoxels;
    if (std::system("command -v vdb_print >/dev/null 2>&1") != 0)
        GTEST_SKIP() << "vdb_print (libopenvdb-tools) is not installed";
    FILE* p = popen(("vdb_print -l " + q(dir / "p.vdb") + " 2>&1").c_str(), "r");
    std::string out;
    char buf[4096];
    size_t n;
    while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
    ASSERT_EQ(pclose(p), 0) << out;
    EXPECT_THAT(out, HasSubstr("density"));
    EXPECT_THAT(out, HasSubstr("Name: gradient"));  // the stored channels
    // vdb_print -l lists "active voxel count" per grid; the density grid's must match.
    EXPECT_THAT(out, HasSubstr(std::to_string(active))) << out;
}

TEST(ConvertCli, InterruptLeavesNoPartialStore) {
    test::TempDir dir;
    const std::string out = (dir / "i.volcast").string();
    const pid_t pid = fork();
    if (pid == 0) {
        execl(VOLCAST_BINARY, VOLCAST_BINARY, "convert", "synthetic:marschner-lobb:320", "-q",
              "-o", out.c_str(), nullptr);
        _exit(127);
    }
    // Wait until the temporary store exists, so the signal lands mid-conversion (slow builds,
    // e.g. AddressSanitizer, take several seconds for the float range pass before it).
    bool started = false;
    for (int i = 0; i < 6000 && !started; ++i) {
        usleep(10000);
        for (const auto& e : fs::directory_iterator(dir.path()))
            started = started || e.path().filename().string().find(".partial-") != std::string::npos;
    }
    kill(pid, SIGINT);
    if (!started) {
        waitpid(pid, nullptr, 0);  // no orphan writing into a removed folder
        FAIL() << "the conversion never started";
    }
    int status = 0;
    waitpid(pid, &status, 0);
    ASSERT_TRUE(WIFEXITED(status));
    EXPECT_NE(WEXITSTATUS(status), 0);
    EXPECT_TRUE(fs::is_empty(dir.path())) << "a partial store was left behind";
}

TEST(ConvertCli, TheNextConversionRemovesThePartialStoreOfAKilledOne) {
    // SIGKILL (or the OOM killer, or a power cut) gives a conversion no chance to clean up.
    test::TempDir dir;
    const std::string out = (dir / "k.volcast").string();
    const pid_t pid = fork();
    if (pid == 0) {
        execl(VOLCAST_BINARY, VOLCAST_BINARY, "convert", "synthetic:marschner-lobb:320", "-q", "-o",
              out.c_str(), nullptr);
        _exit(127);
    }
    bool started = false;
    for (int i = 0; i < 6000 && !started; ++i) {
        usleep(10000);
        for (const auto& e : fs::directory_iterator(dir.path()))
            started =
                started || e.path().filename().string().find(".partial-") != std::string::npos;
    }
    kill(pid, SIGKILL);
    waitpid(pid, nullptr, 0);
    ASSERT_TRUE(started) << "the conversion never started";
    ASSERT_FALSE(fs::is_empty(dir.path()));  // what the killed process left
    const CommandResult r = volcastCommand("convert synthetic:shepp-logan:32 -o " + q(out));
    ASSERT_EQ(r.exitCode, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("no longer runs"));
    ASSERT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
    EXPECT_TRUE(fs::is_directory(out));
}

TEST(ConvertCli, BackgroundBelowIsLossyOnPurposeAndSaysSo) {
    test::TempDir dir;
    const CommandResult r = volcastCommand(
        "convert synthetic:shepp-logan:32 --background-below -900 -o " + q(dir / "s.volcast"));
    ASSERT_EQ(r.exitCode, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("stored as the background -900 (lossy"));
    const CommandResult info = volcastCommand("info " + q(dir / "s.volcast"));
    EXPECT_THAT(info.output, HasSubstr("values in (-inf, -900] stored as it"));
    const CommandResult both = volcastCommand(
        "convert synthetic:shepp-logan:32 --background-below -900 "
        "--background-range -1000,-900 -o " +
        q(dir / "t.volcast"));
    EXPECT_EQ(both.exitCode, 2);
    EXPECT_THAT(both.output, HasSubstr("give one of them"));
    EXPECT_FALSE(fs::exists(dir / "t.volcast"));
}

TEST(ConvertCli, VerifyChecksEveryFileAndRenderRefusesADamagedChunk) {
    test::TempDir dir;
    const fs::path s = dir / "s.volcast";
    ASSERT_EQ(volcastCommand("convert synthetic:shepp-logan:40 -q -o " + q(s)).exitCode, 0);
    const CommandResult good = volcastCommand("verify " + q(s));
    EXPECT_EQ(good.exitCode, 0) << good.output;
    EXPECT_THAT(good.output, HasSubstr(": ok (format 2"));

    // The largest chunk of level 0, which every view of the phantom needs.
    fs::path chunk;
    for (const auto& e : fs::directory_iterator(s / "L0"))
        if (chunk.empty() || e.file_size() > fs::file_size(chunk)) chunk = e.path();
    if (std::system("command -v vdb_print >/dev/null 2>&1") == 0) {  // stock OpenVDB reads it
        const CommandResult p = test::shellCommand("vdb_print -l " + q(chunk));
        EXPECT_EQ(p.exitCode, 0) << p.output;
        EXPECT_THAT(p.output, HasSubstr("density@"));
    }
    std::string bytes = test::fileBytes(chunk);
    bytes[bytes.size() / 2] = char(bytes[bytes.size() / 2] ^ 1);
    test::writeBytes(chunk, bytes);
    const std::string rel = "L0/" + chunk.filename().string();

    const CommandResult bad = volcastCommand("verify " + q(s) + " --json");
    EXPECT_EQ(bad.exitCode, 1) << bad.output;
    const auto j = nlohmann::json::parse(bad.output);
    ASSERT_EQ(j.size(), 1u);
    EXPECT_FALSE(j[0]["ok"].get<bool>());
    ASSERT_EQ(j[0]["problems"].size(), 1u);
    EXPECT_THAT(j[0]["problems"][0].get<std::string>(), HasSubstr(rel + ": damaged (checksum"));

    const CommandResult render =
        volcastCommand("render " + q(s) + " -o " + q(dir / "x.png") + " --width 32 -q");
    EXPECT_EQ(render.exitCode, 1) << render.output;
    EXPECT_THAT(render.output, HasSubstr(rel + ": damaged"));
    EXPECT_FALSE(fs::exists(dir / "x.png"));
}
