#include "store/Verify.h"

#include "core/Error.h"
#include "store/Manifest.h"
#include "store/VdbFile.h"

#include <tbb/parallel_for.h>

#include <algorithm>
#include <map>
#include <mutex>
#include <set>

namespace fs = std::filesystem;

namespace volcast::store {
namespace {

using GridNames = std::set<std::string>;

struct Check {
    fs::path folder;
    StoreManifest manifest;
    std::mutex mutex;
    VerifyReport report;

    void problem(std::string text) {
        std::lock_guard<std::mutex> lock(mutex);
        report.problems.push_back(std::move(text));
    }
    /// Reads @p relative whole against its digest; counts it.
    vdb::MemoryFile read(const std::string& relative) {
        vdb::MemoryFile file = vdb::readStoreFile(folder, manifest, relative);
        std::lock_guard<std::mutex> lock(mutex);
        ++report.filesChecked;
        report.bytesChecked += int64_t(file.size());
        return file;
    }
    /// The grids each chunk file must hold, from the summary's non-empty bricks.
    std::map<std::string, GridNames> expectedGrids();
    void checkChunk(const std::string& relative, const GridNames& expected);
    void noteUnlistedFiles(const std::set<std::string>& chunks);
};

std::map<std::string, GridNames> Check::expectedGrids() {
    std::map<std::string, GridNames> grids;
    const vdb::MemoryFile summary = read(SUMMARY_FILE);
    for (const LevelInfo& l : manifest.levels) {
        const int level = l.layout.level;
        const auto name = summaryGridName(level, Channel::Density, false);
        auto minima = openvdb::gridPtrCast<openvdb::FloatGrid>(summary.readGrid(name));
        if (!minima) fail(ErrorCategory::Format, summary.name(), ": grid ", name, " is not float");
        int64_t bricks = 0;
        for (auto it = minima->tree().cbeginValueOn(); it; ++it, ++bricks) {
            const openvdb::Coord c = it.getCoord();
            const Index3 brick{c.x(), c.y(), c.z()};
            for (int a = 0; a < 3; ++a)
                if (brick[a] < 0 || brick[a] >= l.layout.bricks[a])
                    fail(ErrorCategory::Format, summary.name(), ": level ", level, " lists brick ",
                         brick[0], ",", brick[1], ",", brick[2], " outside the volume");
            GridNames& g = grids[chunkPath(level, chunkOf(brick, manifest.chunkBricks))];
            for (Channel ch : manifest.channels) g.insert(brickGridName(ch, brick));
        }
        if (bricks != l.nonEmptyBricks)
            problem(str(summary.name(), ": level ", level, " has ", bricks,
                        " non-empty bricks, the manifest records ", l.nonEmptyBricks));
    }
    return grids;
}

void Check::checkChunk(const std::string& relative, const GridNames& expected) {
    try {
        const vdb::MemoryFile file = read(relative);
        const std::vector<std::string> names = file.gridNames();
        const GridNames held(names.begin(), names.end());
        std::vector<std::string> missing, extra;
        std::set_difference(expected.begin(), expected.end(), held.begin(), held.end(),
                            std::back_inserter(missing));
        std::set_difference(held.begin(), held.end(), expected.begin(), expected.end(),
                            std::back_inserter(extra));
        if (!missing.empty())
            problem(str(file.name(), ": lacks ", missing.size(), " grids of non-empty bricks (",
                        missing.front(), (missing.size() > 1 ? ", ..." : ""), ")"));
        if (!extra.empty())
            problem(str(file.name(), ": holds ", extra.size(), " grids the summary does not list (",
                        extra.front(), (extra.size() > 1 ? ", ..." : ""), ")"));
    } catch (const Error& e) {
        problem(e.message());
    }
}

void Check::noteUnlistedFiles(const std::set<std::string>& chunks) {
    std::error_code ec;
    for (auto it = fs::recursive_directory_iterator(folder, ec);
         !ec && it != fs::recursive_directory_iterator(); it.increment(ec)) {
        if (!it->is_regular_file()) continue;
        const std::string relative = fs::relative(it->path(), folder).generic_string();
        if (relative != MANIFEST_FILE && relative != SUMMARY_FILE && !chunks.count(relative))
            report.notes.push_back(str((folder / relative).string(), ": not part of the store"));
    }
}

}  // namespace

VerifyReport verifyStore(const fs::path& folder) {
    Check check;
    check.folder = folder;
    try {
        check.manifest = readManifest(folder / MANIFEST_FILE);
    } catch (const Error& e) {
        check.report.problems.push_back(e.message());
        return check.report;
    }
    vdb::initOnce();
    check.report.formatVersion = check.manifest.formatVersion;
    if (check.manifest.formatVersion < 2)
        check.report.notes.push_back(
            "format 1 records no checksums: only the files' sizes and structure were checked "
            "(convert again to get a store that can be verified)");
    std::map<std::string, GridNames> expected;
    try {
        expected = check.expectedGrids();
    } catch (const Error& e) {
        check.problem(e.message());
    }
    std::vector<std::string> chunks;
    for (const LevelInfo& l : check.manifest.levels)
        for (const Index3& c : l.chunkFiles) chunks.push_back(chunkPath(l.layout.level, c));
    tbb::parallel_for(size_t(0), chunks.size(), [&](size_t i) {
        auto it = expected.find(chunks[i]);
        check.checkChunk(chunks[i], it == expected.end() ? GridNames{} : it->second);
    });
    const std::set<std::string> listed(chunks.begin(), chunks.end());
    for (const auto& [relative, grids] : expected)
        if (!listed.count(relative))
            check.problem(str((folder / relative).string(), ": holds non-empty bricks (",
                              *grids.begin(), ") but the manifest lists no such chunk file"));
    check.noteUnlistedFiles(listed);
    std::sort(check.report.problems.begin(), check.report.problems.end());
    return check.report;
}

}  // namespace volcast::store
