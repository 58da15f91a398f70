#pragma once
/// @file OutputPath.h
/// Outputs appear whole or not at all: work goes to a temporary sibling of the final path,
/// which is renamed over it on commit() and removed otherwise (exceptions, interrupts). A
/// process killed outright (SIGKILL, the OOM killer, a power cut) cannot remove its own: the
/// next OutputPath for the same final path removes those whose process no longer runs.

#include <filesystem>
#include <string>

namespace volcast {

class OutputPath {
public:
    /// Refuses (Error(Usage)) an existing @p finalPath unless @p force, and an output folder
    /// that does not exist or cannot be written (Error(Io)); both name the path.
    OutputPath(std::filesystem::path finalPath, bool force);
    /// Removes the temporary file or folder unless commit() succeeded.
    ~OutputPath();
    OutputPath(const OutputPath&) = delete;
    OutputPath& operator=(const OutputPath&) = delete;

    /// Where to write: "<dir>/.<name>.partial-<host>-<pid>" (a file or a folder, as the caller
    /// wants). Constructing one removes the partial outputs of the same final path left by
    /// processes of this host that no longer run, and logs each.
    const std::filesystem::path& temp() const { return mTemp; }
    const std::filesystem::path& final() const { return mFinal; }
    /// Renames temp() to final(), replacing an existing final() (only possible with force).
    void commit();

private:
    std::filesystem::path mFinal;
    std::filesystem::path mTemp;
    bool mCommitted = false;
};

/// Writes @p text to @p path through an OutputPath: whole or not at all, every write checked
/// (Error(Io) naming the path).
void writeTextFile(const std::filesystem::path& path, const std::string& text, bool force);

}  // namespace volcast
