#pragma once
/// @file MemoryStream.h
/// Seekable std::streambufs over bytes in memory, for OpenVDB's stream-based reading and
/// writing (private to src/store).

#include <algorithm>
#include <cstring>
#include <ios>
#include <streambuf>
#include <vector>

namespace volcast::store::vdb {

/// A seekable output stream into memory (OpenVDB seeks back to patch each grid's offsets).
class MemoryOutBuf : public std::streambuf {
public:
    const std::vector<char>& bytes() const { return mBytes; }

protected:
    int_type overflow(int_type c) override {
        if (traits_type::eq_int_type(c, traits_type::eof())) return traits_type::not_eof(c);
        const char ch = traits_type::to_char_type(c);
        xsputn(&ch, 1);
        return c;
    }
    std::streamsize xsputn(const char* s, std::streamsize n) override {
        const size_t end = mPos + size_t(n);
        if (end > mBytes.size()) {
            if (end > mBytes.capacity()) mBytes.reserve(std::max(end, 2 * mBytes.capacity()));
            mBytes.resize(end);
        }
        std::memcpy(mBytes.data() + mPos, s, size_t(n));
        mPos = end;
        return n;
    }
    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode) override {
        const off_type base = dir == std::ios_base::beg   ? 0
                              : dir == std::ios_base::cur ? off_type(mPos)
                                                          : off_type(mBytes.size());
        if (base + off < 0 || base + off > off_type(mBytes.size())) return pos_type(off_type(-1));
        mPos = size_t(base + off);
        return pos_type(base + off);
    }
    pos_type seekpos(pos_type pos, std::ios_base::openmode which) override {
        return seekoff(off_type(pos), std::ios_base::beg, which);
    }

private:
    std::vector<char> mBytes;
    size_t mPos = 0;
};

/// A seekable input stream over bytes in memory: a seek outside them fails.
class MemoryInBuf : public std::streambuf {
public:
    MemoryInBuf(const char* data, size_t n) {
        char* p = const_cast<char*>(data);  // the get area is only read
        setg(p, p, p + n);
    }

protected:
    pos_type seekoff(off_type off, std::ios_base::seekdir dir, std::ios_base::openmode) override {
        const off_type size = egptr() - eback();
        const off_type base = dir == std::ios_base::beg   ? 0
                              : dir == std::ios_base::cur ? off_type(gptr() - eback())
                                                          : size;
        if (base + off < 0 || base + off > size) return pos_type(off_type(-1));
        setg(eback(), eback() + base + off, egptr());
        return pos_type(base + off);
    }
    pos_type seekpos(pos_type pos, std::ios_base::openmode which) override {
        return seekoff(off_type(pos), std::ios_base::beg, which);
    }
};

}  // namespace volcast::store::vdb
