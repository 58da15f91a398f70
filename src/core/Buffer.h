#pragma once
/// @file Buffer.h
/// std::vector storage that is not zero-filled on resize, for buffers that are written in
/// full right after (zero-filling brick buffers was ~5% of a conversion).

#include <memory>
#include <new>
#include <utility>
#include <vector>

namespace volcast {

template <typename T, typename Base = std::allocator<T>>
struct DefaultInitAllocator : Base {
    template <typename U>
    struct rebind {
        using other =
            DefaultInitAllocator<U, typename std::allocator_traits<Base>::template rebind_alloc<U>>;
    };
    using Base::Base;
    /// Default-initialisation: no value for trivial types.
    template <typename U>
    void construct(U* p) noexcept(std::is_nothrow_default_constructible_v<U>) {
        ::new (static_cast<void*>(p)) U;
    }
    template <typename U, typename... Args>
    void construct(U* p, Args&&... args) {
        std::allocator_traits<Base>::construct(static_cast<Base&>(*this), p,
                                               std::forward<Args>(args)...);
    }
};

/// A float buffer whose resize() leaves new elements uninitialised.
using FloatBuffer = std::vector<float, DefaultInitAllocator<float>>;
/// Bytes that are filled before they are read (a file read whole).
using ByteBuffer = std::vector<char, DefaultInitAllocator<char>>;

}  // namespace volcast
