#pragma once
/// @file HeaderFields.h
/// The key-value fields of a text header (NRRD "field: value", MetaImage "Key = Value") and
/// the typed reads both formats make of them, with errors that name the file, the key and the
/// value. Private to converters/raw.

#include "converters/VolumeSource.h"

#include <cstdint>
#include <fstream>
#include <initializer_list>
#include <map>
#include <string>
#include <vector>

namespace volcast::rawdetail {

/// How a format's errors name a key: NRRD says "required field 'sizes'" and "sizes: 3 4",
/// MetaImage "required key DimSize" and "DimSize = 3 4".
struct HeaderStyle {
    const char* noun;       ///< "field" or "key"
    bool quoteKeys;         ///< 'sizes' or DimSize
    const char* separator;  ///< between key and value in errors: ": " or " = "
};
inline constexpr HeaderStyle NRRD_STYLE{"field", true, ": "};
inline constexpr HeaderStyle META_STYLE{"key", false, " = "};

class HeaderFields {
public:
    HeaderFields(std::string path, HeaderStyle style) : mPath(std::move(path)), mStyle(style) {}

    const std::string& path() const { return mPath; }
    void set(const std::string& key, const std::string& value) { mFields[key] = value; }
    /// The value of @p key, or nullptr.
    const std::string* find(const std::string& key) const;
    /// The first of @p keys present, or nullptr; @p found (when given) names it.
    const std::string* findAny(std::initializer_list<const char*> keys,
                               std::string* found = nullptr) const;
    /// The value of @p key; throws Error(Input) when it is missing.
    const std::string& require(const std::string& key) const;

    /// Throws Error(Input): "<path>: <key><separator><value>: <problem>".
    [[noreturn]] void bad(const std::string& key, const std::string& value,
                          const std::string& problem) const;

    /// @p text (a word of @p key's value) as an integer.
    int64_t integer(const std::string& key, const std::string& text) const;
    /// @p text (a word of @p key's @p value) as a finite number; with @p allowNan "nan" (any
    /// case) gives NaN, as NRRD writes it for non-spatial axes.
    double number(const std::string& key, const std::string& value, const std::string& text,
                  bool allowNan = false) const;
    /// Exactly @p count numbers (finite) or integers, separated by white space.
    std::vector<double> numbers(const std::string& key, const std::string& value,
                                size_t count) const;
    std::vector<int64_t> integers(const std::string& key, const std::string& value,
                                  size_t count) const;
    /// True/False, 1/0, yes/no (any case).
    bool boolean(const std::string& key, const std::string& value) const;
    /// @p value (of @p key) as a voxel type; throws Error(Input) "<path>: <key>: ...".
    DType dtype(const std::string& key, const std::string& value) const;

private:
    std::string mPath;
    HeaderStyle mStyle;
    std::map<std::string, std::string> mFields;
};

/// The header file @p path opened for reading (binary); throws Error(Input) "<path>: file not
/// found" or "<path>: cannot open the file".
std::ifstream openHeaderFile(const std::string& path);

/// @p s without leading and trailing white space.
std::string trim(const std::string& s);
/// @p s in lower case (ASCII).
std::string lower(std::string s);
/// The white-space separated words of @p s.
std::vector<std::string> words(const std::string& s);

}  // namespace volcast::rawdetail
