#pragma once
/// @file VdbFile.h
/// Writing and reading .vdb files (private to src/store, like all OpenVDB code). Both sides
/// work on the file's bytes in memory: the writer hashes what it writes, and the reader parses
/// only bytes whose size and checksum it has checked (Integrity.h).

#include "store/Integrity.h"
#include "store/Manifest.h"
#include "store/VdbUtil.h"

#include <filesystem>
#include <map>
#include <string>
#include <vector>

namespace volcast::store::vdb {

/// Writes @p bytes to @p path with one checked write loop (io::File's std::ofstream made a
/// system call per 8^3 leaf and never checked the stream, so a full disk left a truncated
/// file). Returns their size and checksum; throws Error(Io) naming @p path.
FileDigest writeBytes(const std::filesystem::path& path, const std::vector<char>& bytes);

/// Writes what openvdb::io::File::write() writes, byte for byte: the archive is serialised in
/// memory, then written by writeBytes(). Returns the file's size and checksum; throws Error(Io)
/// naming @p path.
FileDigest writeFile(const std::filesystem::path& path, const openvdb::GridPtrVec& grids,
                     const openvdb::MetaMap& meta, uint32_t compression);

/// A .vdb file parsed from its bytes: the header and grid descriptors when constructed, any
/// grid on request. Nothing reads outside the bytes, every grid read has its own stream (reads
/// from several threads run in parallel), and OpenVDB's exceptions, stream failures and failed
/// allocations all become Error(Format) naming the file.
class MemoryFile {
public:
    /// @p name names the file in errors.
    MemoryFile(std::string name, ByteBuffer bytes);

    const std::string& name() const { return mName; }
    size_t size() const { return mBytes.size(); }
    bool hasGrid(const std::string& grid) const { return mGrids.count(grid) != 0; }
    /// Names of the grids, sorted.
    std::vector<std::string> gridNames() const;
    /// Reads grid @p grid; Error(Format) naming the file and grid when it is absent or corrupt.
    openvdb::GridBase::Ptr readGrid(const std::string& grid) const;

private:
    struct Header;
    std::string mName;
    ByteBuffer mBytes;
    std::shared_ptr<const Header> mHeader;
    std::map<std::string, openvdb::io::GridDescriptor> mGrids;
};

/// File @p relative of the store in @p folder, read whole and checked against @p manifest's
/// digest of it (readFileChecked), ready to parse.
MemoryFile readStoreFile(const std::filesystem::path& folder, const StoreManifest& manifest,
                         const std::string& relative);

}  // namespace volcast::store::vdb
