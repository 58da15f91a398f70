#pragma once
/// @file AllocationLimit.h
/// A per-thread ceiling on single allocations, for third-party parsers that allocate what a
/// length in a file says before they read it (GDCM reads a damaged 4-byte length as a 4 GiB
/// buffer, and clears it, before the read fails). While a limit is set on a thread, operator
/// new there throws std::bad_alloc for any single request above it, which the parser's caller
/// turns into an error naming the file. volcast replaces the global operator new and delete
/// for this (plain malloc and free underneath); sanitizer builds keep their own allocator and
/// rely on the length walks alone.

#include <cstddef>

namespace volcast {

class AllocationLimit {
public:
    /// No single allocation on this thread above @p bytes while alive (nesting keeps the
    /// tighter limit).
    explicit AllocationLimit(size_t bytes);
    ~AllocationLimit();
    AllocationLimit(const AllocationLimit&) = delete;
    AllocationLimit& operator=(const AllocationLimit&) = delete;

private:
    size_t mSaved;
};

}  // namespace volcast
