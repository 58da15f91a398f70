#include "store/VdbFile.h"

#include "core/Error.h"

#include <openvdb/Exceptions.h>
#include <openvdb/io/Archive.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ios>
#include <memory>
#include <ostream>
#include <streambuf>
#include <system_error>
#include <utility>

namespace fs = std::filesystem;

namespace volcast::store::vdb {
namespace {

/// strerror() is not thread-safe, and chunks are written from several threads.
std::string errorText(int err) {
    return std::generic_category().message(err);
}

/// A seekable output stream on a file descriptor with a 1 MiB buffer: std::filebuf hands every
/// write of 1 KiB or more straight to writev(), so io::File's own stream made one system call
/// per 8^3 leaf (a fifth of a conversion's time went to the kernel's per-write cost).
class FileStreamBuf : public std::streambuf {
public:
    explicit FileStreamBuf(const fs::path& path) : mPath(path), mBuffer(new char[BUFFER_BYTES]) {
        mFd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);  // & ~umask
        if (mFd < 0) {
            const int err = errno;
            fail(ErrorCategory::Io, path.string(), ": cannot create (", errorText(err), ")");
        }
        setp(mBuffer.get(), mBuffer.get() + BUFFER_BYTES);
    }
    ~FileStreamBuf() override {
        if (mFd >= 0) ::close(mFd);
    }
    /// Flushes and closes; returns the file's size. Throws Error(Io) naming the file if any
    /// write failed.
    int64_t close() {
        const bool flushed = flush();
        struct stat st {};
        if (flushed && ::fstat(mFd, &st) != 0) mErrno = errno;
        const int fd = std::exchange(mFd, -1);
        if (::close(fd) != 0 && mErrno == 0) mErrno = errno;
        if (!flushed || mErrno != 0)
            fail(ErrorCategory::Io, mPath.string(), ": cannot write (",
                 errorText(mErrno ? mErrno : EIO), ")");
        return int64_t(st.st_size);
    }

protected:
    int_type overflow(int_type c) override {
        if (!flush()) return traits_type::eof();
        if (!traits_type::eq_int_type(c, traits_type::eof())) {
            *pptr() = traits_type::to_char_type(c);
            pbump(1);
        }
        return traits_type::not_eof(c);
    }
    std::streamsize xsputn(const char* s, std::streamsize n) override {
        if (n > epptr() - pptr()) {
            if (!flush()) return 0;
            if (n >= epptr() - pbase()) return writeAll(s, size_t(n)) ? n : 0;
        }
        std::memcpy(pptr(), s, size_t(n));
        pbump(int(n));
        return n;
    }
    int sync() override { return flush() ? 0 : -1; }
    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode) override {
        if (!flush()) return pos_type(off_type(-1));
        const int whence = dir == std::ios_base::beg   ? SEEK_SET
                           : dir == std::ios_base::cur ? SEEK_CUR
                                                       : SEEK_END;
        return pos_type(off_type(::lseek(mFd, off, whence)));
    }
    pos_type seekpos(pos_type pos, std::ios_base::openmode which) override {
        return seekoff(off_type(pos), std::ios_base::beg, which);
    }

private:
    bool writeAll(const char* p, size_t n) {
        while (n > 0) {
            const ssize_t w = ::write(mFd, p, n);
            if (w < 0 && errno == EINTR) continue;
            if (w <= 0) {
                mErrno = w < 0 ? errno : ENOSPC;
                return false;
            }
            p += w;
            n -= size_t(w);
        }
        return true;
    }
    bool flush() {
        const bool ok = mErrno == 0 && writeAll(pbase(), size_t(pptr() - pbase()));
        setp(mBuffer.get(), mBuffer.get() + BUFFER_BYTES);
        return ok;
    }

    fs::path mPath;
    static constexpr size_t BUFFER_BYTES = size_t(1) << 20;
    std::unique_ptr<char[]> mBuffer;  // not value-initialised: filled before it is written
    int mFd = -1;
    int mErrno = 0;
};

}  // namespace

int64_t writeFile(const fs::path& path, const openvdb::GridPtrVec& grids,
                  const openvdb::MetaMap& meta, uint32_t compression) {
    struct Writer : openvdb::io::Archive {
        void writeTo(std::ostream& os, const openvdb::GridPtrVec& g,
                     const openvdb::MetaMap& m) const {
            Archive::write(os, g, /*seekable=*/true, m);
        }
    };
    FileStreamBuf file(path);
    auto failed = [&](const char* what) {
        file.close();  // throws first, with errno, when a write or seek was refused
        fail(ErrorCategory::Io, path.string(), ": cannot write (", what, ")");
    };
    try {
        Writer archive;
        archive.setCompression(compression);
        std::ostream os(&file);
        os.exceptions(std::ios_base::badbit | std::ios_base::failbit);
        archive.writeTo(os, grids, meta);
    } catch (const std::ios_base::failure& e) {  // our stream's failed write or seek
        failed(e.what());
    } catch (const openvdb::Exception& e) {
        failed(e.what());
    }
    return file.close();
}

}  // namespace volcast::store::vdb
