#include "core/OutputPath.h"

#include "core/Error.h"
#include "core/Log.h"

#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <fstream>
#include <optional>

namespace fs = std::filesystem;

namespace volcast {
namespace {

/// This machine's name: partial outputs carry it, so that a shared folder never sees another
/// machine's live conversion as abandoned.
std::string hostName() {
    char name[HOST_NAME_MAX + 1] = {};
    if (::gethostname(name, sizeof name - 1) != 0 || !name[0]) return "host";
    std::string s(name);
    for (char& c : s)
        if (c == '/' || c == '.' || c == '-') c = '_';  // one field of the partial name
    return s;
}

/// "<prefix><pid>" or "<prefix><pid>.old" naming a process that no longer runs: its pid.
std::optional<pid_t> abandonedBy(const std::string& entry, const std::string& prefix) {
    if (entry.compare(0, prefix.size(), prefix) != 0) return std::nullopt;
    std::string rest = entry.substr(prefix.size());
    if (rest.size() > 4 && rest.compare(rest.size() - 4, 4, ".old") == 0)
        rest.resize(rest.size() - 4);
    if (rest.empty() || rest.size() > 9 ||
        rest.find_first_not_of("0123456789") != std::string::npos)
        return std::nullopt;
    const pid_t pid = pid_t(std::stol(rest));
    if (pid <= 0 || pid == ::getpid()) return std::nullopt;
    // Only "no such process" counts: EPERM means it runs under another user.
    if (::kill(pid, 0) == 0 || errno != ESRCH) return std::nullopt;
    return pid;
}

/// Removes the partial outputs named @p prefix followed by a pid in @p dir, left by processes
/// of this machine that no longer run (killed, out of memory, a power cut), and says so.
void removeAbandoned(const fs::path& dir, const std::string& prefix) {
    std::error_code ec;
    for (const auto& e : fs::directory_iterator(dir, ec)) {
        const std::string name = e.path().filename().string();
        const auto pid = abandonedBy(name, prefix);
        if (!pid) continue;
        std::error_code rm;
        fs::remove_all(e.path(), rm);
        if (rm)
            logWarning(str(e.path().string(), ": cannot remove this partial output of process ",
                           *pid, ", which no longer runs: ", rm.message()));
        else
            logInfo(str("removed ", e.path().string(), ": a partial output of process ", *pid,
                        ", which no longer runs"));
    }
}

}  // namespace

OutputPath::OutputPath(fs::path finalPath, bool force) : mFinal(std::move(finalPath)) {
    if (mFinal.empty()) fail(ErrorCategory::Usage, "no output path given (use -o PATH)");
    while (!mFinal.empty() && !mFinal.has_filename()) mFinal = mFinal.parent_path();  // "a/"
    std::error_code ec;
    if (fs::exists(mFinal, ec) && !force)
        fail(ErrorCategory::Usage, mFinal.string(), ": already exists (", optionName("force"),
             " replaces it)");
    fs::path dir = mFinal.parent_path().empty() ? fs::path(".") : mFinal.parent_path();
    if (!fs::is_directory(dir, ec))
        fail(ErrorCategory::Io, mFinal.string(), ": output folder ", dir.string(),
             " does not exist");
    if (::access(dir.c_str(), W_OK) != 0)
        fail(ErrorCategory::Io, mFinal.string(), ": output folder ", dir.string(),
             " is not writable");
    // Appended piecewise: GCC 12 at -O3 flags '"." + string' with a false -Wrestrict.
    std::string prefix(".");
    prefix += mFinal.filename().string();
    prefix += ".partial-";
    prefix += hostName();
    prefix += "-";
    removeAbandoned(dir, prefix);
    mTemp = dir / (prefix + std::to_string(::getpid()));
    fs::remove_all(mTemp, ec);
}

OutputPath::~OutputPath() {
    if (!mCommitted) {
        std::error_code ec;
        fs::remove_all(mTemp, ec);
    }
}

void OutputPath::commit() {
    std::error_code ec;
    if (fs::exists(mFinal, ec)) {
        // Move the old output aside first so that a failure leaves one of the two intact.
        fs::path old = mTemp.string() + ".old";
        fs::rename(mFinal, old, ec);
        if (ec) fail(ErrorCategory::Io, mFinal.string(), ": cannot replace: ", ec.message());
        fs::rename(mTemp, mFinal, ec);
        if (ec) {
            fs::rename(old, mFinal);
            fail(ErrorCategory::Io, mFinal.string(), ": cannot rename output: ", ec.message());
        }
        fs::remove_all(old, ec);
    } else {
        fs::rename(mTemp, mFinal, ec);
        if (ec) fail(ErrorCategory::Io, mFinal.string(), ": cannot rename output: ", ec.message());
    }
    mCommitted = true;
}

void writeTextFile(const fs::path& path, const std::string& text, bool force) {
    OutputPath out(path, force);
    {
        std::ofstream file(out.temp(), std::ios::binary);
        file << text;
        file.close();
        if (!file) fail(ErrorCategory::Io, path.string(), ": cannot write");
    }
    out.commit();
}

}  // namespace volcast
