#include "core/AllocationLimit.h"

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <new>

namespace volcast {
namespace {
thread_local size_t tLimit = SIZE_MAX;
}

AllocationLimit::AllocationLimit(size_t bytes) : mSaved(tLimit) {
    tLimit = std::min(tLimit, bytes);
}

AllocationLimit::~AllocationLimit() {
    tLimit = mSaved;
}

}  // namespace volcast

#if defined(__SANITIZE_ADDRESS__)
#define VOLCAST_SANITIZER 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(memory_sanitizer)
#define VOLCAST_SANITIZER 1
#endif
#endif

#ifndef VOLCAST_SANITIZER
// The replaceable global allocation functions: malloc and free, as libstdc++'s own, with the
// thread's limit checked first. Exported, so that every library of the process binds to them.
#define VOLCAST_EXPORT __attribute__((visibility("default")))

namespace {
void* allocate(size_t n) {
    if (n > volcast::tLimit) throw std::bad_alloc();
    for (;;) {
        if (void* p = std::malloc(n ? n : 1)) return p;
        std::new_handler handler = std::get_new_handler();
        if (!handler) throw std::bad_alloc();
        handler();
    }
}
void* allocateAligned(size_t n, std::align_val_t al) {
    if (n > volcast::tLimit) throw std::bad_alloc();
    const size_t a = std::max(size_t(al), sizeof(void*));
    void* p = nullptr;
    if (posix_memalign(&p, a, n ? n : 1) != 0) throw std::bad_alloc();
    return p;
}
}  // namespace

VOLCAST_EXPORT void* operator new(size_t n) {
    return allocate(n);
}
VOLCAST_EXPORT void* operator new[](size_t n) {
    return allocate(n);
}
VOLCAST_EXPORT void* operator new(size_t n, const std::nothrow_t&) noexcept {
    try {
        return allocate(n);
    } catch (...) {
        return nullptr;
    }
}
VOLCAST_EXPORT void* operator new[](size_t n, const std::nothrow_t&) noexcept {
    try {
        return allocate(n);
    } catch (...) {
        return nullptr;
    }
}
VOLCAST_EXPORT void* operator new(size_t n, std::align_val_t al) {
    return allocateAligned(n, al);
}
VOLCAST_EXPORT void* operator new[](size_t n, std::align_val_t al) {
    return allocateAligned(n, al);
}
VOLCAST_EXPORT void operator delete(void* p) noexcept {
    std::free(p);
}
VOLCAST_EXPORT void operator delete[](void* p) noexcept {
    std::free(p);
}
VOLCAST_EXPORT void operator delete(void* p, size_t) noexcept {
    std::free(p);
}
VOLCAST_EXPORT void operator delete[](void* p, size_t) noexcept {
    std::free(p);
}
VOLCAST_EXPORT void operator delete(void* p, const std::nothrow_t&) noexcept {
    std::free(p);
}
VOLCAST_EXPORT void operator delete[](void* p, const std::nothrow_t&) noexcept {
    std::free(p);
}
VOLCAST_EXPORT void operator delete(void* p, std::align_val_t) noexcept {
    std::free(p);
}
VOLCAST_EXPORT void operator delete[](void* p, std::align_val_t) noexcept {
    std::free(p);
}
VOLCAST_EXPORT void operator delete(void* p, size_t, std::align_val_t) noexcept {
    std::free(p);
}
VOLCAST_EXPORT void operator delete[](void* p, size_t, std::align_val_t) noexcept {
    std::free(p);
}
#endif
