#pragma once
/// @file Verify.h
/// A whole-store check for stores copied between machines (`volcast verify`).

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace volcast::store {

struct VerifyReport {
    int formatVersion = 0;  ///< 0 when the manifest could not be read
    int64_t filesChecked = 0, bytesChecked = 0;
    std::vector<std::string> problems;  ///< each names its file; sorted
    std::vector<std::string> notes;     ///< not damage: files the store does not list, ...
    bool ok() const { return problems.empty(); }
};

/// Checks the store @p folder: the manifest (every field, the pyramid, and a files table that
/// lists exactly the summary and the chunk files), then every file's size and checksum, and
/// that each file parses and holds exactly the grids the summary implies: one per stored
/// channel of each non-empty brick, in that brick's chunk. Reports every problem, not only the
/// first; throws nothing for a damaged store. Format-1 stores record no checksums: their
/// files' structure is checked and a note says so.
VerifyReport verifyStore(const std::filesystem::path& folder);

}  // namespace volcast::store
