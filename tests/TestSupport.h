#pragma once
/// Shared helpers for the GoogleTest suites: where the real data lives and scratch folders.

#include "converters/VolumeSource.h"
#include "core/Error.h"
#include "core/System.h"

#include <gtest/gtest.h>

#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>
#include <algorithm>
#include <array>
#include <atomic>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <optional>
#include <random>
#include <string>
#include <vector>

namespace volcast::test {

/// The shared real-data folder: $VOLCAST_DATA, else ../shared/data beside the checkout
/// (VOLCAST_SOURCE_DIR is the repository root, set by CMake).
inline std::filesystem::path dataDir() {
    if (const char* env = std::getenv("VOLCAST_DATA"); env && *env) return env;
    return std::filesystem::path(VOLCAST_SOURCE_DIR) / ".." / "shared" / "data";
}

/// Skips the current test with a clear message when the shared data set @p name is absent.
#define VOLCAST_REQUIRE_DATA(name)                                                           \
    do {                                                                                     \
        if (!std::filesystem::exists(::volcast::test::dataDir() / (name)))                  \
            GTEST_SKIP() << "shared data " << (::volcast::test::dataDir() / (name))          \
                         << " is absent (set VOLCAST_DATA to the folder of shared/data)";   \
    } while (false)

/// A fresh, empty folder for one test, removed when the object goes out of scope.
class TempDir {
public:
    TempDir() {
        const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
        std::string name = info ? std::string(info->test_suite_name()) + "." + info->name()
                                : std::string("volcast");
        // Unique per object too: a test may hold several at once.
        static std::atomic<int> serial{0};
        mPath = std::filesystem::temp_directory_path() /
                ("volcast-test-" + name + "-" + std::to_string(::getpid()) + "-" +
                 std::to_string(serial++));
        std::filesystem::remove_all(mPath);
        std::filesystem::create_directories(mPath);
    }
    ~TempDir() {
        std::error_code ec;
        std::filesystem::remove_all(mPath, ec);
    }
    TempDir(const TempDir&) = delete;
    TempDir& operator=(const TempDir&) = delete;
    const std::filesystem::path& path() const { return mPath; }
    std::filesystem::path operator/(const std::string& name) const { return mPath / name; }

private:
    std::filesystem::path mPath;
};

/// While alive, the kernel refuses writes that would grow a file past @p bytes (EFBIG,
/// "File too large"), as a full disk would part way through a file, and it works for root,
/// where permissions would not. SIGXFSZ, which would kill the test, is ignored meanwhile.
class FileSizeLimit {
public:
    explicit FileSizeLimit(rlim_t bytes) {
        EXPECT_EQ(getrlimit(RLIMIT_FSIZE, &mSaved), 0);
        mSavedHandler = std::signal(SIGXFSZ, SIG_IGN);
        EXPECT_NE(mSavedHandler, SIG_ERR);
        rlimit limit = mSaved;
        limit.rlim_cur = bytes;
        EXPECT_EQ(setrlimit(RLIMIT_FSIZE, &limit), 0);
    }
    ~FileSizeLimit() {
        setrlimit(RLIMIT_FSIZE, &mSaved);
        if (mSavedHandler != SIG_ERR) std::signal(SIGXFSZ, mSavedHandler);
    }
    FileSizeLimit(const FileSizeLimit&) = delete;
    FileSizeLimit& operator=(const FileSizeLimit&) = delete;

private:
    rlimit mSaved{};
    void (*mSavedHandler)(int) = nullptr;
};

/// Runs @p f under a FileSizeLimit of @p bytes and returns the Error it threw, if any. Callers
/// assert on it after the limit is lifted, so that the test's own output is not refused.
inline std::optional<Error> errorUnderFileSizeLimit(rlim_t bytes, const std::function<void()>& f) {
    const FileSizeLimit limit(bytes);
    try {
        f();
    } catch (const Error& e) {
        return e;
    }
    return std::nullopt;
}

/// @p p in single quotes, for the shell commands of shellCommand() and volcastCommand().
/// The message of the volcast::Error that @p f throws; "" when it throws none.
inline std::string errorOf(const std::function<void()>& f) {
    try {
        f();
    } catch (const Error& e) {
        return e.message();
    }
    return "";
}

/// Every plane of @p source, from its next plane on (z-major, x fastest).
inline std::vector<float> readAllPlanes(VolumeSource& source) {
    const auto& d = source.info().dims;
    std::vector<float> out(size_t(d[0] * d[1] * (d[2] - source.nextPlane())));
    source.readPlanes(d[2] - source.nextPlane(), out.data());
    return out;
}

/// The world position (mm) of voxel (i, j, k): origin + direction * (spacing .* index).
inline std::array<double, 3> worldPosition(const VolumeInfo& info, double i, double j, double k) {
    const double idx[3] = {i * info.spacingMm[0], j * info.spacingMm[1], k * info.spacingMm[2]};
    std::array<double, 3> p = info.originMm;
    for (int r = 0; r < 3; ++r)
        for (int c = 0; c < 3; ++c) p[size_t(r)] += info.direction[size_t(r * 3 + c)] * idx[c];
    return p;
}

/// How two volumes agree voxel by voxel at the same world positions.
struct WorldComparison {
    int64_t voxels = 0;       ///< voxels of a
    double maxOffGridMm = 0;  ///< largest distance of a voxel of a from the nearest one of b
    int64_t outside = 0;      ///< voxels of a whose nearest voxel is outside b
    int64_t differing = 0;    ///< voxels where same(value in a, value in b) is false
};

/// Reads both sources whole and looks each voxel of @p a up at the nearest voxel of @p b (its
/// index there from the inverse of b's direction x spacing, orthogonal up to rounding).
inline WorldComparison compareAtWorldPositions(VolumeSource& a, VolumeSource& b,
                                               const std::function<bool(float, float)>& same) {
    const VolumeInfo& ia = a.info();
    const VolumeInfo& ib = b.info();
    const std::vector<float> va = readAllPlanes(a), vb = readAllPlanes(b);
    WorldComparison out;
    for (int64_t k = 0; k < ia.dims[2]; ++k)
        for (int64_t j = 0; j < ia.dims[1]; ++j)
            for (int64_t i = 0; i < ia.dims[0]; ++i, ++out.voxels) {
                const auto p = worldPosition(ia, double(i), double(j), double(k));
                int64_t idx[3];
                bool inside = true;
                for (int c = 0; c < 3; ++c) {
                    double t = 0;
                    for (int r = 0; r < 3; ++r)
                        t += ib.direction[size_t(r * 3 + c)] *
                             (p[size_t(r)] - ib.originMm[size_t(r)]);
                    t /= ib.spacingMm[size_t(c)];
                    idx[c] = std::llround(t);
                    out.maxOffGridMm = std::max(
                        out.maxOffGridMm, std::fabs(t - double(idx[c])) * ib.spacingMm[size_t(c)]);
                    inside &= idx[c] >= 0 && idx[c] < ib.dims[size_t(c)];
                }
                if (!inside) {
                    ++out.outside;
                    continue;
                }
                const size_t na = size_t((k * ia.dims[1] + j) * ia.dims[0] + i);
                const size_t nb = size_t((idx[2] * ib.dims[1] + idx[1]) * ib.dims[0] + idx[0]);
                if (!same(va[na], vb[nb])) ++out.differing;
            }
    return out;
}

inline std::string q(const std::filesystem::path& p) { return "'" + p.string() + "'"; }

struct CommandResult {
    int exitCode = -1;
    std::string output;  // stdout and stderr
};

/// Runs @p command in a shell, capturing stdout and stderr.
inline CommandResult shellCommand(const std::string& command) {
    CommandResult r;
    FILE* p = popen((command + " 2>&1").c_str(), "r");
    char buf[4096];
    size_t n;
    while ((n = fread(buf, 1, sizeof buf, p)) > 0) r.output.append(buf, n);
    const int status = pclose(p);
    r.exitCode = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
    return r;
}

/// Runs the volcast binary with @p args (no shell) in a child process that must succeed, and
/// returns the child's own peak RSS in MiB (runMeasured: not floored by this process's).
inline double volcastPeakRssMiB(const std::vector<std::string>& args) {
    const ChildRun r = runMeasured(VOLCAST_BINARY, args);
    EXPECT_TRUE(r.succeeded()) << args.front();
    EXPECT_GT(r.peakRssBytes, 0) << args.front();
    return double(r.peakRssBytes) / (1024.0 * 1024.0);
}

/// Runs the volcast binary with @p args.
inline CommandResult volcastCommand(const std::string& args) {
    return shellCommand(std::string(VOLCAST_BINARY) + " " + args);
}

/// One byte-level damage of @p bytes, drawn from @p rng, at offsets below @p within: a bit flip,
/// a 0xFFFFFFFF word, a zeroed span or a truncation (what copies of real files suffer).
/// `volcast convert INPUT -q -o OUTPUT` fails (a non-zero exit) with an error holding
/// @p message and leaves nothing at OUTPUT.
inline void expectConvertRefused(const std::filesystem::path& input,
                                 const std::filesystem::path& output, const std::string& message) {
    const CommandResult r = volcastCommand("convert " + q(input) + " -q -o " + q(output));
    EXPECT_NE(r.exitCode, 0);
    EXPECT_NE(r.output.find(message), std::string::npos) << r.output;
    EXPECT_FALSE(std::filesystem::exists(output));
}

inline void damage(std::string& bytes, std::mt19937& rng, size_t within) {
    const size_t end = std::min(bytes.size(), within);
    const size_t at = std::uniform_int_distribution<size_t>(0, end - 1)(rng);
    switch (rng() % 4) {
        case 0:
            bytes[at] = char(bytes[at] ^ (1 << (rng() % 8)));
            break;
        case 1:
            for (size_t i = at; i < std::min(at + 4, bytes.size()); ++i) bytes[i] = char(0xFF);
            break;
        case 2:
            for (size_t i = at; i < std::min(at + 1 + rng() % 64, bytes.size()); ++i) bytes[i] = 0;
            break;
        default:
            bytes.resize(at);
            break;
    }
}

inline std::string fileBytes(const std::filesystem::path& p) {
    std::ifstream in(p, std::ios::binary);
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

inline void writeBytes(const std::filesystem::path& p, const std::string& bytes) {
    std::ofstream(p, std::ios::binary | std::ios::trunc) << bytes;
}

}  // namespace volcast::test
