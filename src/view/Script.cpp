#include "view/Script.h"

#include "core/Error.h"

#include <fstream>
#include <iterator>

namespace fs = std::filesystem;

namespace volcast::view {
namespace {

std::string readText(const fs::path& path) {
    std::ifstream in(path);
    if (!in) fail(ErrorCategory::Io, path.string(), ": cannot read");
    return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

fs::path pathOf(const nlohmann::json& value) {
    return value.get<std::string>();
}

}  // namespace

ScriptPlayer::ScriptPlayer(const fs::path& file) : mFile(file) {
    const auto doc = nlohmann::json::parse(readText(file), nullptr, false);
    if (doc.is_discarded() || !doc.contains("actions") || !doc["actions"].is_array())
        fail(ErrorCategory::Usage, file.string(), ": expected {\"actions\": [...]}");
    for (const auto& a : doc["actions"]) mActions.push_back(a);
}

void ScriptPlayer::advance(ScriptTarget& target, bool converged) {
    if (mWaitFrames > 0) --mWaitFrames;
    while (!finished() && mWaitFrames == 0 && !(mWaitConverged && !converged)) {
        mWaitConverged = false;
        const nlohmann::json& a = mActions[mNext++];
        try {
            if (!perform(a, target)) break;
        } catch (const Error& e) {
            fail(ErrorCategory::Usage, mFile.string(), ": action ", a.dump(), ": ", e.message());
        } catch (const nlohmann::json::exception& e) {
            fail(ErrorCategory::Usage, mFile.string(), ": action ", a.dump(), ": ", e.what());
        }
    }
}

bool ScriptPlayer::perform(const nlohmann::json& a, ScriptTarget& t) {
    if (a.contains("camera"))
        t.setCamera(parseCamera(a["camera"].dump(), "script camera"));
    else if (a.contains("orbit"))
        t.orbitBy(a["orbit"].at(0).get<double>(), a["orbit"].at(1).get<double>());
    else if (a.contains("tf"))
        t.loadTransferFunction(pathOf(a["tf"]));
    else if (a.contains("resize"))
        t.resizeImage(a["resize"].at(0).get<int>(), a["resize"].at(1).get<int>());
    else if (a.contains("iconify"))
        t.iconify();
    else if (a.contains("restore"))
        t.restore();
    else if (a.contains("frames"))
        mWaitFrames = a["frames"].get<int>();
    else if (a.contains("waitConverged"))
        mWaitConverged = true;
    else if (a.contains("screenshot"))
        t.screenshot(pathOf(a["screenshot"]));
    else if (a.contains("preview"))
        t.forcePreview(a["preview"].get<int>());
    else if (a.contains("panel"))
        t.showPanel(a["panel"].get<bool>());
    else if (a.contains("windowShot"))
        return t.windowShot(pathOf(a["windowShot"])), false;
    else if (a.contains("saveTf"))
        t.saveTransferFunction(pathOf(a["saveTf"]));
    else if (a.contains("saveCamera"))
        t.saveCamera(pathOf(a["saveCamera"]));
    else if (a.contains("quit"))
        return t.quit(), false;
    else
        fail(ErrorCategory::Usage, "unknown action");
    return true;
}

}  // namespace volcast::view
