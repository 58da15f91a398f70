#pragma once
/// @file VdbFile.h
/// Writing .vdb files (private to src/volume, like all OpenVDB code).

#include "store/VdbUtil.h"

#include <filesystem>

namespace volcast::store::vdb {

/// What openvdb::io::File::write() writes, byte for byte, through a 1 MiB buffer on the file
/// descriptor, with every write checked. io::File's std::ofstream issues one system call per
/// 8^3 leaf (std::filebuf hands every write of 1 KiB or more straight to writev(); the
/// kernel's per-write cost was a fifth of a conversion) and OpenVDB never checks the stream,
/// so a full disk left a truncated file behind. Returns the file's size; throws Error(Io)
/// naming @p path.
int64_t writeFile(const std::filesystem::path& path, const openvdb::GridPtrVec& grids,
                  const openvdb::MetaMap& meta, uint32_t compression);

}  // namespace volcast::store::vdb
