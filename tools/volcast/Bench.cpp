#include "Bench.h"

#include "converters/raw/RawReader.h"
#include "core/Error.h"
#include "core/Log.h"
#include "core/System.h"
#include "volume/StoreReader.h"

#include <algorithm>

#include <nlohmann/json.hpp>

#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

namespace fs = std::filesystem;

namespace volcast::cli {
namespace {

double now() {
    return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch())
        .count();
}

/// A CT-like uint16 test volume: a ball of nested shells with a smooth texture, zero (the
/// background) outside, so about 38% of the voxels are active.
void writeVolume(const fs::path& path, int64_t n) {
    std::ofstream out(path, std::ios::binary);
    std::vector<uint16_t> plane(size_t(n * n));
    const double c = 0.5 * double(n - 1);
    for (int64_t z = 0; z < n; ++z) {
        for (int64_t y = 0; y < n; ++y)
            for (int64_t x = 0; x < n; ++x) {
                const double dx = (x - c) / n, dy = (y - c) / n, dz = (z - c) / n;
                const double r = std::sqrt(dx * dx + dy * dy + dz * dz);
                double v = 0;
                if (r < 0.45)
                    v = 1000 + 800 * std::cos(40 * r) + 150 * std::sin(0.3 * x) * std::cos(0.2 * y);
                plane[size_t(y * n + x)] = uint16_t(std::clamp(v, 0.0, 65535.0));
            }
        out.write(reinterpret_cast<const char*>(plane.data()), std::streamsize(plane.size() * 2));
    }
    if (!out) fail(ErrorCategory::Io, path.string(), ": cannot write the benchmark volume");
}

int64_t folderBytes(const fs::path& dir) {
    int64_t total = 0;
    for (const auto& e : fs::recursive_directory_iterator(dir))
        if (e.is_regular_file()) total += int64_t(e.file_size());
    return total;
}

struct ChildResult {
    int status = 0;
    double seconds = 0;
    int64_t peakRss = 0;
};

/// Runs @p program with @p args in a child process (output discarded): its own peak RSS is
/// what we report.
ChildResult runProgram(std::string self, const std::vector<std::string>& args) {
    std::vector<char*> argv;
    argv.push_back(self.data());
    std::vector<std::string> copy = args;
    for (auto& a : copy) argv.push_back(a.data());
    argv.push_back(nullptr);
    const double t0 = now();
    const pid_t pid = fork();
    if (pid == 0) {
        if (std::FILE* null = std::fopen("/dev/null", "w")) dup2(fileno(null), STDOUT_FILENO);
        execv(self.c_str(), argv.data());
        _exit(127);
    }
    ChildResult r;
    rusage usage{};
    wait4(pid, &r.status, 0, &usage);
    r.seconds = now() - t0;
    r.peakRss = int64_t(usage.ru_maxrss) * 1024;
    return r;
}

ChildResult runSelf(const std::vector<std::string>& args) {
    return runProgram(fs::read_symlink("/proc/self/exe").string(), args);
}

}  // namespace

/// volcast bench dicom DIR: our conversion (gradients, pyramid, Blosc) against dcm2niix, the
/// peer a user would otherwise reach for, on the same folder in the same run.
int benchDicom(const Args& a) {
    if (a.positional.size() != 2)
        fail(ErrorCategory::Usage, "volcast bench dicom: expected a DICOM folder");
    const fs::path dir = a.getOr("dir", fs::temp_directory_path().string());
    const std::string input = a.positional[1];
    const int repeats = 3;
    std::vector<double> ours, peer;
    int64_t oursRss = 0, peerRss = 0;
    const fs::path store = dir / "volcast-bench-dicom.volcast";
    const fs::path niiDir = dir / "volcast-bench-dcm2niix";
    const bool havePeer = std::system("command -v dcm2niix >/dev/null 2>&1") == 0;
    for (int i = 0; i < repeats; ++i) {
        const ChildResult r = runSelf({"convert", input, "-o", store.string(), "--force", "-q"});
        if (!WIFEXITED(r.status) || WEXITSTATUS(r.status) != 0)
            fail(ErrorCategory::Internal, "bench: the conversion of ", input, " failed");
        ours.push_back(r.seconds);
        oursRss = std::max(oursRss, r.peakRss);
        if (havePeer) {
            fs::remove_all(niiDir);
            fs::create_directories(niiDir);
            const ChildResult p = runProgram("/usr/bin/dcm2niix",
                                             {"-o", niiDir.string(), "-f", "out", input});
            peer.push_back(p.seconds);
            peerRss = std::max(peerRss, p.peakRss);
        }
    }
    auto median = [](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v[v.size() / 2];
    };
    store::StoreReader reader(store);
    const double voxels = double(reader.manifest().levels[0].layout.voxelCount());
    std::printf("volcast convert: median %.2f s of %d (%.1f M voxels/s), peak RSS %s, %s written\n",
                median(ours), repeats, voxels / median(ours) / 1e6, formatBytes(oursRss).c_str(),
                formatBytes(folderBytes(store)).c_str());
    if (havePeer)
        std::printf("dcm2niix:        median %.2f s of %d, peak RSS %s (no gradients, no pyramid)\n",
                    median(peer), repeats, formatBytes(peerRss).c_str());
    else
        std::printf("dcm2niix: not installed (apt-get install dcm2niix)\n");
    fs::remove_all(store);
    fs::remove_all(niiDir);
    return 0;
}

int runBench(const Args& a) {
    if (!a.positional.empty() && a.positional[0] == "dicom") return benchDicom(a);
    if (a.positional.empty() || a.positional[0] != "convert")
        fail(ErrorCategory::Usage, "volcast bench: expected 'convert' or 'dicom' (see 'volcast help bench')");
    std::vector<int64_t> sizes;
    std::string list = a.getOr("sizes", "512,1024");
    for (size_t start = 0; start <= list.size();) {
        size_t at = list.find(',', start);
        if (at == std::string::npos) at = list.size();
        sizes.push_back(std::stoll(list.substr(start, at - start)));
        start = at + 1;
    }
    const fs::path dir = a.getOr("dir", fs::temp_directory_path().string());
    const std::string gradient = a.getOr("gradient", "cd6");
    nlohmann::json results = nlohmann::json::array();
    std::printf("%-6s %10s %10s %12s %12s %10s %12s\n", "size", "read s", "convert s",
                "Mvox/s", "read Mvox/s", "peak RSS", "written");
    for (int64_t n : sizes) {
        const fs::path raw = dir / str("volcast-bench_", n, "x", n, "x", n, "_uint16.raw");
        const fs::path store = dir / str("volcast-bench-", n, ".volcast");
        writeVolume(raw, n);
        // The I/O floor: stream the same file through the same reader, doing nothing else.
        const double t0 = now();
        {
            auto src = openRawFamily(raw.string(), RawOptions{});
            std::vector<float> plane(size_t(n * n));
            for (int64_t z = 0; z < n; ++z) src->readPlanes(1, plane.data());
        }
        const double readSeconds = now() - t0;
        const ChildResult r = runSelf({"convert", raw.string(), "-o", store.string(), "--force",
                                       "-q", "--gradient", gradient});
        if (!WIFEXITED(r.status) || WEXITSTATUS(r.status) != 0)
            fail(ErrorCategory::Internal, "bench: the conversion of ", raw.string(), " failed");
        const int64_t written = folderBytes(store);
        const double voxels = double(n) * double(n) * double(n);
        std::printf("%-6lld %10.2f %10.2f %12.1f %12.1f %10s %12s\n", (long long)n, readSeconds,
                    r.seconds, voxels / r.seconds / 1e6, voxels / readSeconds / 1e6,
                    formatBytes(r.peakRss).c_str(), formatBytes(written).c_str());
        std::fflush(stdout);
        results.push_back({{"size", n}, {"readSeconds", readSeconds},
                           {"convertSeconds", r.seconds},
                           {"voxelsPerSecond", voxels / r.seconds},
                           {"peakRssBytes", r.peakRss}, {"bytesWritten", written},
                           {"inputBytes", int64_t(voxels) * 2}, {"gradient", gradient}});
        fs::remove(raw);
        fs::remove_all(store);
    }
    if (a.has("json")) std::cout << results.dump(2) << "\n";
    return 0;
}

}  // namespace volcast::cli
