#pragma once
/// @file Fragments.h
/// The fragment items of encapsulated pixel data, read from the file before GDCM decodes them,
/// for the checks of codec headers that GDCM trusts (Rle.h, Codestream.h).

#include "core/Buffer.h"

#include <cstdint>
#include <functional>
#include <optional>
#include <string>

namespace volcast::dicomdetail {

/// What a visitor of fragments says: a problem to stop with, or nothing to go on.
using FragmentVisitor =
    std::function<std::optional<std::string>(int64_t item, const ByteBuffer& bytes)>;

/// Reads the items of the encapsulated pixel data whose value starts at byte @p pos of @p path
/// (@p fileSize bytes), item 0 being the basic offset table, up to the sequence delimiter or
/// @p maxItems items, and calls @p visit with at most @p prefix bytes of each (all of it when
/// @p prefix is 0). Returns the first problem: the visitor's, an item that is not one, or one
/// that runs past the end of the file. @p items receives the number of items read.
std::optional<std::string> visitFragments(const std::string& path, uint64_t pos, uint64_t fileSize,
                                          int64_t maxItems, size_t prefix,
                                          const FragmentVisitor& visit, int64_t& items);

}  // namespace volcast::dicomdetail
