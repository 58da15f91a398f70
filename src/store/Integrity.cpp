#include "store/Integrity.h"

#include "core/Error.h"

#include <xxhash.h>

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <system_error>

namespace volcast::store {

uint64_t checksum(const void* data, size_t n) {
    return XXH3_64bits(data, n);
}

FileDigest digestOf(const void* data, size_t n) {
    return {int64_t(n), checksum(data, n)};
}

std::string checksumHex(uint64_t v) {
    char text[17];
    std::snprintf(text, sizeof text, "%016llx", static_cast<unsigned long long>(v));
    return text;
}

std::optional<uint64_t> parseChecksumHex(const std::string& s) {
    if (s.size() != 16) return std::nullopt;
    uint64_t v = 0;
    for (char c : s) {
        const int d = c >= '0' && c <= '9' ? c - '0' : c >= 'a' && c <= 'f' ? c - 'a' + 10 : -1;
        if (d < 0) return std::nullopt;
        v = v << 4 | uint64_t(d);
    }
    return v;
}

namespace {

/// Closes the descriptor on every path out.
struct Fd {
    int fd;
    ~Fd() {
        if (fd >= 0) ::close(fd);
    }
};

}  // namespace

ByteBuffer readFileChecked(const std::filesystem::path& path, const FileDigest* expected) {
    Fd file{::open(path.c_str(), O_RDONLY | O_CLOEXEC)};
    if (file.fd < 0) {
        const int err = errno;
        if (err == ENOENT)
            fail(ErrorCategory::Format, path.string(),
                 ": missing (the store lists it; was the store copied in part?)");
        ioFail(path.string(), "open", err);
    }
    struct stat st {};
    if (::fstat(file.fd, &st) != 0) ioFail(path.string(), "read its size", errno);
    if (!S_ISREG(st.st_mode)) fail(ErrorCategory::Format, path.string(), ": not a regular file");
    const int64_t size = int64_t(st.st_size);
    if (expected && size != expected->bytes)
        fail(ErrorCategory::Format, path.string(), ": ", size, " bytes, the manifest records ",
             expected->bytes, " (the file was truncated, extended or replaced)");
    ByteBuffer bytes(static_cast<size_t>(size));
    for (size_t done = 0; done < bytes.size();) {
        const ssize_t r = ::read(file.fd, bytes.data() + done, bytes.size() - done);
        if (r < 0 && errno == EINTR) continue;
        if (r < 0) ioFail(path.string(), "read", errno);
        if (r == 0)
            fail(ErrorCategory::Format, path.string(), ": ended after ", done, " of ", size,
                 " bytes while being read");
        done += size_t(r);
    }
    if (expected) {
        const uint64_t sum = checksum(bytes.data(), bytes.size());
        if (sum != expected->xxh3)
            fail(ErrorCategory::Format, path.string(), ": damaged (checksum ", checksumHex(sum),
                 ", the manifest records ", checksumHex(expected->xxh3), ")");
    }
    return bytes;
}

}  // namespace volcast::store
