#include "store/LeafFile.h"

#include "core/Error.h"
#include "store/MemoryStream.h"
#include "store/VdbFile.h"

#include <openvdb/io/Archive.h>
#include <openvdb/io/Compression.h>
#include <openvdb/io/DelayedLoadMetadata.h>
#include <openvdb/io/GridDescriptor.h>

#include <algorithm>
#include <limits>
#include <map>
#include <ostream>
#include <string>
#include <tuple>
#include <typeinfo>

namespace volcast::store::vdb {
namespace {

namespace io = openvdb::io;
using openvdb::Coord;

/// Archive's protected writing steps.
struct Archiver : io::Archive {
    using Archive::setGridCompression;
    using Archive::writeHeader;
};

/// An output stream into memory carrying the stream state OpenVDB's writers read.
struct ByteStream {
    MemoryOutBuf buffer;
    std::ostream os{&buffer};
    explicit ByteStream(uint32_t compression) {
        os.exceptions(std::ios_base::badbit | std::ios_base::failbit);
        io::setDataCompression(os, compression);
    }
    size_t size() const { return buffer.bytes().size(); }
};

template <typename T>
void put(std::ostream& os, const T& value) {
    os.write(reinterpret_cast<const char*>(&value), sizeof(T));
}

void putBytes(std::ostream& os, const std::string& bytes) {
    os.write(bytes.data(), std::streamsize(bytes.size()));
}

/// The tree's node types for a standard 5-4-3 tree of @p GridT.
template <typename GridT>
struct Nodes {
    using TreeT = typename GridT::TreeType;
    using RootT = typename TreeT::RootNodeType;
    using Upper = typename RootT::ChildNodeType;  // 32^3 children
    using Lower = typename Upper::ChildNodeType;  // 16^3 children
    using LeafT = typename TreeT::LeafNodeType;
    using ValueT = typename TreeT::ValueType;
    static Coord upperOrigin(const Coord& c) { return c & ~(Upper::DIM - 1); }
    static Coord lowerOrigin(const Coord& c) { return c & ~(Lower::DIM - 1); }
    /// Bytes a node counts in Tree::memUsage() without its children (tools::memUsage's rule).
    template <typename NodeT>
    static openvdb::Index64 ownBytes() {
        return NodeT::NUM_VALUES * sizeof(typename NodeT::UnionType) +
               2 * NodeT::NodeMaskType::memUsage() + sizeof(Coord);
    }
};

/// The order in which a tree visits its leaves: upper nodes by origin (the root's map), then
/// lower nodes and leaves by their offsets in their parents. (A sort moves whole leaves, so
/// leaves made in that order are left alone.)
template <typename GridT>
void sortInTreeOrder(std::vector<typename Nodes<GridT>::LeafT>& leaves) {
    using N = Nodes<GridT>;
    auto key = [](const typename N::LeafT& l) {
        const Coord& o = l.origin();
        return std::make_tuple(N::upperOrigin(o), N::Upper::coordToOffset(o),
                               N::Lower::coordToOffset(o));
    };
    auto before = [&](const auto& a, const auto& b) { return key(a) < key(b); };
    if (!std::is_sorted(leaves.begin(), leaves.end(), before))
        std::sort(leaves.begin(), leaves.end(), before);
}

/// LeafNode::writeBuffers() of a leaf whose voxels are all active, without the copy that
/// io::writeCompressedValues() makes to gather active values: with mask compression on, such
/// a leaf has no inactive values to describe, and its values are written as they are.
template <typename LeafT>
void writeFullLeafBuffers(std::ostream& os, const LeafT& leaf, bool toHalf) {
    using T = typename LeafT::ValueType;
    leaf.getValueMask().save(os);
    put(os, int8_t(io::NO_MASK_OR_INACTIVE_VALS));
    const uint32_t compression = io::getDataCompression(os);
    if (toHalf)
        io::HalfWriter<io::RealToHalf<T>::isReal, T>::write(os, leaf.buffer().data(), LeafT::SIZE,
                                                            compression);
    else
        io::writeData(os, leaf.buffer().data(), LeafT::SIZE, compression);
}

/// What InternalNode::writeTopology() writes after its masks for a node without tiles: the
/// same bytes for every such node of a type, whichever children it has, since mask
/// compression skips children and every other value is the background.
template <typename NodeT, typename ValueT>
std::string tileFreeValues(const ValueT& background, bool toHalf, uint32_t compression) {
    std::vector<ValueT> values(NodeT::NUM_VALUES, background);
    ByteStream s(compression);
    io::setGridBackgroundValuePtr(s.os, &background);
    const typename NodeT::NodeMaskType none;
    io::writeCompressedValues(s.os, values.data(), NodeT::NUM_VALUES, none, none, toHalf);
    return std::string(s.buffer.bytes().begin(), s.buffer.bytes().end());
}

/// Bytes of LeafNode::writeBuffers() between the compression flag byte and the data block
/// that io::writeData() writes (the inactive values and the selection mask it may need).
template <typename LeafT>
size_t maskCompressionExtras(int8_t flag) {
    size_t n = 0;
    if (flag == io::NO_MASK_AND_ONE_INACTIVE_VAL || flag == io::MASK_AND_ONE_INACTIVE_VAL)
        n += sizeof(typename LeafT::ValueType);
    if (flag == io::MASK_AND_TWO_INACTIVE_VALS) n += 2 * sizeof(typename LeafT::ValueType);
    if (flag == io::MASK_AND_NO_INACTIVE_VALS || flag == io::MASK_AND_ONE_INACTIVE_VAL ||
        flag == io::MASK_AND_TWO_INACTIVE_VALS)
        n += LeafT::NodeMaskType::memUsage();
    return n;
}

}  // namespace

struct LeafFileWriter::Impl {
    explicit Impl(uint32_t c) : compression(c), file(c) {}
    uint32_t compression;
    ByteStream file;
    Archiver archive;
    io::StreamMetadata::Ptr streamMeta = std::make_shared<io::StreamMetadata>();
    size_t countAt = 0;
    int32_t count = 0;
    std::map<std::string, std::string> tileFree;  ///< tileFreeValues() by node type and background

    /// The leaves' buffers, each compressed once, and what the delayed-load metadata records of
    /// them: each leaf's mask-compression flag and the size of its data block.
    template <typename GridT>
    std::vector<char> leafBuffers(const LeafGrid<GridT>& g, io::DelayedLoadMetadata& delayed);
    template <typename GridT>
    void writeTopology(const LeafGrid<GridT>& g);
    template <typename GridT>
    openvdb::GridBase::Ptr metadataOf(const LeafGrid<GridT>& g, io::DelayedLoadMetadata& delayed);
    template <typename NodeT, typename ValueT>
    const std::string& tileFreeBytes(const ValueT& background, bool toHalf);
};

LeafFileWriter::LeafFileWriter(const openvdb::MetaMap& fileMeta, uint32_t compression)
    : mImpl(std::make_unique<Impl>(compression)) {
    initOnce();
    CHECK((compression & io::COMPRESS_ACTIVE_MASK) != 0);
    std::ostream& os = mImpl->file.os;
    // What Archive::write() sets up before its header.
    io::setStreamMetadataPtr(os, mImpl->streamMeta, /*transfer=*/false);
    io::setWriteGridStatsMetadata(os, true);
    mImpl->archive.setCompression(compression);
    mImpl->archive.writeHeader(os, /*seekable=*/true);
    fileMeta.writeMeta(os);
    mImpl->countAt = mImpl->file.size();
    put(os, int32_t(0));  // the grid count, patched by write()
}

LeafFileWriter::~LeafFileWriter() = default;

template <typename NodeT, typename ValueT>
const std::string& LeafFileWriter::Impl::tileFreeBytes(const ValueT& background, bool toHalf) {
    std::string key = typeid(NodeT).name();
    key.append(reinterpret_cast<const char*>(&background), sizeof(ValueT));
    key.push_back(toHalf ? 'h' : 'f');
    auto it = tileFree.find(key);
    if (it == tileFree.end())
        it = tileFree.emplace(key, tileFreeValues<NodeT>(background, toHalf, compression)).first;
    return it->second;
}

template <typename GridT>
std::vector<char> LeafFileWriter::Impl::leafBuffers(const LeafGrid<GridT>& g,
                                                    io::DelayedLoadMetadata& delayed) {
    using LeafT = typename Nodes<GridT>::LeafT;
    const auto background = g.shell->background();
    const bool toHalf = g.shell->saveFloatAsHalf();
    const uint32_t gridCompression = io::getDataCompression(file.os);
    ByteStream s(gridCompression);
    io::setGridBackgroundValuePtr(s.os, &background);
    const bool sized = (gridCompression & (io::COMPRESS_BLOSC | io::COMPRESS_ZIP)) != 0;
    delayed.resizeMask(g.leaves.size());
    if (sized) delayed.resizeCompressedSize(g.leaves.size());
    const size_t MASK_BYTES = LeafT::NodeMaskType::memUsage();
    for (size_t i = 0; i < g.leaves.size(); ++i) {
        const size_t start = s.size();
        if (g.leaves[i].isDense())
            writeFullLeafBuffers(s.os, g.leaves[i], toHalf);
        else
            g.leaves[i].writeBuffers(s.os, toHalf);
        const int8_t flag = int8_t(s.buffer.bytes()[start + MASK_BYTES]);
        delayed.setMask(i, io::DelayedLoadMetadata::MaskType(flag));
        if (sized)
            delayed.setCompressedSize(
                i, io::DelayedLoadMetadata::CompressedSizeType(s.size() - start - MASK_BYTES - 1 -
                                                               maskCompressionExtras<LeafT>(flag)));
    }
    return s.buffer.bytes();
}

template <typename GridT>
openvdb::GridBase::Ptr LeafFileWriter::Impl::metadataOf(const LeafGrid<GridT>& g,
                                                        io::DelayedLoadMetadata& delayed) {
    using N = Nodes<GridT>;
    // GridBase::addStatsMetadata()'s figures, from the leaves.
    openvdb::CoordBBox bbox;
    openvdb::Index64 voxels = 0;
    openvdb::Index64 bytes = sizeof(typename N::TreeT) + sizeof(typename N::RootT);
    Coord lastUpper(std::numeric_limits<int>::max()), lastLower = lastUpper;
    for (const auto& leaf : g.leaves) {
        leaf.evalActiveBoundingBox(bbox, /*visitVoxels=*/true);
        voxels += leaf.onVoxelCount();
        bytes += leaf.memUsage();
        const Coord upper = N::upperOrigin(leaf.origin()), lower = N::lowerOrigin(leaf.origin());
        if (upper != lastUpper) bytes += N::template ownBytes<typename N::Upper>();
        if (lower != lastLower) bytes += N::template ownBytes<typename N::Lower>();
        lastUpper = upper;
        lastLower = lower;
    }
    openvdb::GridBase::Ptr meta = g.shell->copyGridWithNewTree();
    meta->insertMeta(openvdb::GridBase::META_FILE_BBOX_MIN,
                     openvdb::Vec3IMetadata(bbox.min().asVec3i()));
    meta->insertMeta(openvdb::GridBase::META_FILE_BBOX_MAX,
                     openvdb::Vec3IMetadata(bbox.max().asVec3i()));
    meta->insertMeta(openvdb::GridBase::META_FILE_MEM_BYTES, openvdb::Int64Metadata(bytes));
    meta->insertMeta(openvdb::GridBase::META_FILE_VOXEL_COUNT, openvdb::Int64Metadata(voxels));
    meta->insertMeta(
        openvdb::GridBase::META_FILE_COMPRESSION,
        openvdb::StringMetadata(io::compressionToString(io::getDataCompression(file.os))));
    meta->insertMeta(openvdb::GridBase::META_FILE_DELAYED_LOAD, delayed);
    return meta;
}

template <typename GridT>
void LeafFileWriter::Impl::writeTopology(const LeafGrid<GridT>& g) {
    using N = Nodes<GridT>;
    std::ostream& os = file.os;
    const auto background = g.shell->background();
    const bool toHalf = g.shell->saveFloatAsHalf();
    put(os, int32_t(1));  // TreeBase::writeTopology(): the buffer count
    put(os, toHalf ? io::truncateRealToHalf(background) : background);
    const auto& leaves = g.leaves;
    std::vector<size_t> uppers;  // index of each upper node's first leaf
    for (size_t i = 0; i < leaves.size(); ++i)
        if (i == 0 || N::upperOrigin(leaves[i].origin()) != N::upperOrigin(leaves[i - 1].origin()))
            uppers.push_back(i);
    put(os, openvdb::Index(0));  // tiles
    put(os, openvdb::Index(uppers.size()));
    uppers.push_back(leaves.size());
    for (size_t u = 0; u + 1 < uppers.size(); ++u) {
        const Coord origin = N::upperOrigin(leaves[uppers[u]].origin());
        os.write(reinterpret_cast<const char*>(origin.asPointer()), 3 * sizeof(int32_t));
        typename N::Upper::NodeMaskType upperChildren;
        for (size_t i = uppers[u]; i < uppers[u + 1]; ++i)
            upperChildren.setOn(N::Upper::coordToOffset(leaves[i].origin()));
        upperChildren.save(os);
        typename N::Upper::NodeMaskType().save(os);  // no active tiles
        putBytes(os, tileFreeBytes<typename N::Upper>(background, toHalf));
        for (size_t i = uppers[u]; i < uppers[u + 1];) {
            size_t end = i;
            typename N::Lower::NodeMaskType lowerChildren;
            const Coord lower = N::lowerOrigin(leaves[i].origin());
            for (; end < uppers[u + 1] && N::lowerOrigin(leaves[end].origin()) == lower; ++end)
                lowerChildren.setOn(N::Lower::coordToOffset(leaves[end].origin()));
            lowerChildren.save(os);
            typename N::Lower::NodeMaskType().save(os);
            putBytes(os, tileFreeBytes<typename N::Lower>(background, toHalf));
            for (; i < end; ++i) leaves[i].writeTopology(os, toHalf);
        }
    }
}

template <typename GridT>
void LeafFileWriter::add(LeafGrid<GridT>& g) {
    sortInTreeOrder<GridT>(g.leaves);
    Impl& m = *mImpl;
    std::ostream& os = m.file.os;
    // Archive::writeGrid()'s steps, in its order.
    io::GridDescriptor gd(g.shell->getName(), g.shell->type(), g.shell->saveFloatAsHalf());
    gd.writeHeader(os);
    const size_t offsetsAt = m.file.size();
    gd.writeStreamPos(os);  // patched below
    gd.setGridPos(int64_t(m.file.size()));
    m.archive.setGridCompression(os, *g.shell);
    io::DelayedLoadMetadata delayed;
    const std::vector<char> buffers = m.leafBuffers(g, delayed);
    m.metadataOf(g, delayed)->writeMeta(os);
    g.shell->writeTransform(os);
    m.writeTopology(g);
    gd.setBlockPos(int64_t(m.file.size()));
    os.write(buffers.data(), std::streamsize(buffers.size()));
    gd.setEndPos(int64_t(m.file.size()));
    os.seekp(std::streamoff(offsetsAt));
    gd.writeStreamPos(os);
    gd.seekToEnd(os);
    io::setDataCompression(os, m.compression);
    ++m.count;
}

template void LeafFileWriter::add(LeafGrid<openvdb::FloatGrid>&);
template void LeafFileWriter::add(LeafGrid<openvdb::Vec3SGrid>&);

FileDigest LeafFileWriter::write(const std::filesystem::path& path) {
    std::ostream& os = mImpl->file.os;
    os.seekp(std::streamoff(mImpl->countAt));
    put(os, mImpl->count);
    return writeBytes(path, mImpl->file.buffer.bytes());
}

}  // namespace volcast::store::vdb
