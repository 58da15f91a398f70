#include "core/OutputPath.h"

#include "core/Error.h"

#include <unistd.h>

#include <fstream>

namespace fs = std::filesystem;

namespace volcast {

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
    std::string name(".");
    name += mFinal.filename().string();
    name += ".partial-";
    name += std::to_string(::getpid());
    mTemp = dir / name;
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
