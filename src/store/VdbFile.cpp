#include "store/VdbFile.h"

#include "core/Error.h"
#include "store/MemoryStream.h"

#include <openvdb/Exceptions.h>
#include <openvdb/io/Archive.h>
#include <openvdb/io/GridDescriptor.h>

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <ios>
#include <istream>
#include <ostream>
#include <streambuf>
#include <system_error>

namespace fs = std::filesystem;

namespace volcast::store::vdb {
namespace {

/// OpenVDB allocates what a length in the file says before it reads the bytes (a string, a
/// metadata value, the delayed-load mask), so one damaged length costs up to 4 GiB and seconds
/// of memset before the read fails. This walk checks every such length of the header, the
/// file and grid metadata, the grid descriptors and the transforms against the bytes that
/// remain, before OpenVDB parses anything. (Lengths inside the trees are safe: OpenVDB reads
/// before it fills, so a damaged one fails at the end of the bytes.)
class LengthWalk {
public:
    LengthWalk(const std::string& file, const ByteBuffer& bytes) : mFile(file), mBytes(bytes) {}

    void run() {
        if (i64() != openvdb::OPENVDB_MAGIC) bad("not a VDB file");
        mVersion = u32();
        if (mVersion < openvdb::OPENVDB_FILE_VERSION_NODE_MASK_COMPRESSION ||
            mVersion > openvdb::OPENVDB_FILE_VERSION)
            bad(str("VDB file version ", mVersion, " is not one volcast writes"));
        skip(4 + 4 + 1 + 36);  // library version, grid offsets flag, UUID
        metaMap();
        const uint32_t grids = u32();
        if (grids > mBytes.size() / 40) bad(str("grid count ", grids, " does not fit"));
        for (uint32_t g = 0; g < grids; ++g) descriptor();
    }

private:
    [[noreturn]] void bad(const std::string& what) const {
        fail(ErrorCategory::Format, mFile, ": damaged (", what, " at byte ", mPos, ")");
    }
    void skip(uint64_t n) {
        if (n > mBytes.size() - mPos) bad(str("a length of ", n, " runs past the end"));
        mPos += size_t(n);
    }
    template <typename T>
    T read() {
        T v;
        const size_t at = mPos;
        skip(sizeof(T));
        std::memcpy(&v, mBytes.data() + at, sizeof(T));
        return v;
    }
    uint32_t u32() { return read<uint32_t>(); }
    int64_t i64() { return read<int64_t>(); }
    std::string string() {
        const uint32_t n = u32();
        const size_t at = mPos;
        skip(n);
        return std::string(mBytes.data() + at, n);
    }
    void metaMap() {
        const uint32_t count = u32();
        for (uint32_t i = 0; i < count; ++i) {
            string();  // name
            const std::string type = string();
            const uint32_t size = u32();
            // The delayed-load mask is resized to its leaf count before it is read; every leaf
            // takes more than 64 bytes of the file.
            const size_t value = mPos;
            if (type == "__delayedload" && size >= 4 && read<uint32_t>() > mBytes.size() / 64)
                bad("a delayed-load leaf count that does not fit");
            mPos = value;
            skip(size);
        }
    }
    void descriptor() {
        string();  // unique name
        string();  // grid type
        string();  // instance parent
        const int64_t gridPos = i64(), blockPos = i64(), endPos = i64();
        const auto size = int64_t(mBytes.size());
        if (gridPos < int64_t(mPos) || blockPos < gridPos || endPos < blockPos || endPos > size)
            bad("grid offsets outside the file");
        const size_t next = size_t(endPos);
        mPos = size_t(gridPos);
        u32();  // the grid's compression
        metaMap();
        string();  // the transform's map type
        mPos = next;
    }

    const std::string& mFile;
    const ByteBuffer& mBytes;
    size_t mPos = 0;
    uint32_t mVersion = 0;
};

/// Archive's protected reading steps, in io::File::open()'s order, on any stream.
struct ArchiveReader : openvdb::io::Archive {
    /// Reads the header and file metadata of @p is, tagging it (see tag()); false when the
    /// file has no grid offsets (not written seekable), which volcast never writes.
    bool readStart(std::istream& is, openvdb::io::StreamMetadata::Ptr& meta) {
        readHeader(is);
        meta = tag(is);
        openvdb::MetaMap fileMeta;
        fileMeta.readMeta(is);
        return inputHasGridOffsets();
    }
    /// Gives @p is the file's format version, library version and compression, as
    /// io::File does for its own stream. The stream keeps a plain pointer to the returned
    /// metadata: keep it while the stream is read.
    openvdb::io::StreamMetadata::Ptr tag(std::istream& is) const {
        auto meta = std::make_shared<openvdb::io::StreamMetadata>();
        meta->setSeekable(true);
        openvdb::io::setStreamMetadataPtr(is, meta, /*transfer=*/false);
        auto* self = const_cast<ArchiveReader*>(this);  // these only copy members to the stream
        self->setFormatVersion(is);
        self->setLibraryVersion(is);
        self->setDataCompression(is);
        return meta;
    }
    static int32_t gridCount(std::istream& is) { return readGridCount(is); }
    static void read(openvdb::GridBase::Ptr grid, const openvdb::io::GridDescriptor& gd,
                     std::istream& is) {
        Archive::readGrid(grid, gd, is);
    }
};

/// Runs @p body, turning whatever a parse of damaged bytes throws into Error(Format).
template <typename F>
auto parsing(const std::string& file, const std::string& what, F&& body) {
    try {
        return body();
    } catch (const Error&) {
        throw;
    } catch (const std::bad_alloc&) {
        fail(ErrorCategory::Format, file, ": ", what, " (a size in the file is too large)");
    } catch (const std::exception& e) {  // OpenVDB, stream and Blosc errors alike
        fail(ErrorCategory::Format, file, ": ", what, " (", e.what(), ")");
    }
}

}  // namespace

FileDigest writeBytes(const fs::path& path, const std::vector<char>& bytes) {
    const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
    if (fd < 0) ioFail(path.string(), "create", errno);
    int err = 0;
    for (size_t done = 0; done < bytes.size() && err == 0;) {
        const ssize_t w = ::write(fd, bytes.data() + done, bytes.size() - done);
        if (w < 0 && errno == EINTR) continue;
        if (w <= 0) err = w < 0 ? errno : ENOSPC;
        if (w > 0) done += size_t(w);
    }
    if (::close(fd) != 0 && err == 0) err = errno;
    if (err != 0) ioFail(path.string(), "write", err);
    return digestOf(bytes.data(), bytes.size());
}

FileDigest writeFile(const fs::path& path, const openvdb::GridPtrVec& grids,
                     const openvdb::MetaMap& meta, uint32_t compression) {
    struct Writer : openvdb::io::Archive {
        void writeTo(std::ostream& os, const openvdb::GridPtrVec& g,
                     const openvdb::MetaMap& m) const {
            Archive::write(os, g, /*seekable=*/true, m);
        }
    };
    MemoryOutBuf buffer;
    try {
        Writer archive;
        archive.setCompression(compression);
        std::ostream os(&buffer);
        os.exceptions(std::ios_base::badbit | std::ios_base::failbit);
        archive.writeTo(os, grids, meta);
    } catch (const std::exception& e) {  // OpenVDB's errors and the stream's alike
        fail(ErrorCategory::Io, path.string(), ": cannot write (", e.what(), ")");
    }
    return writeBytes(path, buffer.bytes());
}

struct MemoryFile::Header {
    ArchiveReader archive;
};

MemoryFile::MemoryFile(std::string name, ByteBuffer bytes)
    : mName(std::move(name)), mBytes(std::move(bytes)) {
    LengthWalk(mName, mBytes).run();
    auto header = std::make_shared<Header>();
    parsing(mName, "not a readable VDB file", [&] {
        MemoryInBuf buf(mBytes.data(), mBytes.size());
        std::istream is(&buf);
        is.exceptions(std::ios_base::badbit | std::ios_base::failbit | std::ios_base::eofbit);
        openvdb::io::StreamMetadata::Ptr meta;
        if (!header->archive.readStart(is, meta))
            fail(ErrorCategory::Format, mName, ": a VDB file without grid offsets");
        const int32_t count = ArchiveReader::gridCount(is);
        // A grid descriptor takes at least 40 bytes: a damaged count fails here, not later.
        if (count < 0 || int64_t(count) * 40 > int64_t(mBytes.size()))
            fail(ErrorCategory::Format, mName, ": grid count ", count, " does not fit the file");
        for (int32_t i = 0; i < count; ++i) {
            openvdb::io::GridDescriptor gd;
            gd.read(is);
            if (gd.isInstance())
                fail(ErrorCategory::Format, mName, ": grid ", gd.gridName(),
                     " is an instance, which volcast never writes");
            mGrids.emplace(gd.gridName(), gd);
            gd.seekToEnd(is);
        }
        return 0;
    });
    mHeader = std::move(header);
}

std::vector<std::string> MemoryFile::gridNames() const {
    std::vector<std::string> names;
    for (const auto& [n, gd] : mGrids) names.push_back(n);
    return names;
}

openvdb::GridBase::Ptr MemoryFile::readGrid(const std::string& grid) const {
    auto it = mGrids.find(grid);
    if (it == mGrids.end()) fail(ErrorCategory::Format, mName, ": no grid named ", grid);
    const openvdb::io::GridDescriptor& gd = it->second;
    return parsing(mName, "cannot read grid " + grid, [&] {
        openvdb::GridBase::Ptr g = openvdb::GridBase::createGrid(gd.gridType());
        g->setSaveFloatAsHalf(gd.saveFloatAsHalf());
        MemoryInBuf buf(mBytes.data(), mBytes.size());
        std::istream is(&buf);
        is.exceptions(std::ios_base::badbit | std::ios_base::failbit | std::ios_base::eofbit);
        const auto meta = mHeader->archive.tag(is);
        gd.seekToGrid(is);
        ArchiveReader::read(g, gd, is);
        return g;
    });
}

MemoryFile readStoreFile(const fs::path& folder, const StoreManifest& manifest,
                         const std::string& relative) {
    const fs::path path = folder / relative;
    return MemoryFile(path.string(), readFileChecked(path, manifest.digest(relative)));
}

}  // namespace volcast::store::vdb
