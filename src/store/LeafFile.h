#pragma once
/// @file LeafFile.h
/// Writes a .vdb file whose grids are given as their leaf nodes, without building trees
/// (private to src/store). The bytes are what openvdb::io::File::write() writes for the same
/// grids, UUID aside (tested): the same header, grid descriptors, metadata (including the
/// statistics and delayed-load metadata OpenVDB adds), transform, topology and leaf buffers, in
/// the same order. Two things are cheaper than through a tree: each leaf is compressed once
/// (OpenVDB's writer compresses every leaf twice, once to size it for its delayed-load
/// metadata), and no grid allocates and clears its 32^3- and 16^3-entry internal nodes.

#include "store/Integrity.h"
#include "store/VdbUtil.h"

#include <filesystem>
#include <memory>
#include <vector>

namespace volcast::store::vdb {

/// One grid as its leaves. @p shell carries everything else of the grid: its name, class,
/// metadata, transform, background and half-float flag; its tree is ignored.
template <typename GridT>
struct LeafGrid {
    using LeafT = typename GridT::TreeType::LeafNodeType;
    typename GridT::Ptr shell;
    std::vector<LeafT> leaves;  ///< distinct origins, any order (none: an empty grid)
};

class LeafFileWriter {
public:
    /// @p compression: openvdb::io::COMPRESS_* flags, COMPRESS_ACTIVE_MASK among them.
    LeafFileWriter(const openvdb::MetaMap& fileMeta, uint32_t compression);
    ~LeafFileWriter();
    LeafFileWriter(const LeafFileWriter&) = delete;
    LeafFileWriter& operator=(const LeafFileWriter&) = delete;

    /// Appends @p grid (its leaves are sorted into the tree's order). Names must be unique.
    /// Defined for FloatGrid and Vec3SGrid.
    template <typename GridT>
    void add(LeafGrid<GridT>& grid);

    /// Writes the file (vdb::writeBytes); returns its size and checksum.
    FileDigest write(const std::filesystem::path& path);

private:
    struct Impl;
    std::unique_ptr<Impl> mImpl;
};

}  // namespace volcast::store::vdb
