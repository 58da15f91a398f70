#include "converters/raw/HeaderFields.h"

#include "core/Error.h"

#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <sstream>

namespace volcast::rawdetail {

const std::string* HeaderFields::find(const std::string& key) const {
    const auto it = mFields.find(key);
    return it == mFields.end() ? nullptr : &it->second;
}

const std::string* HeaderFields::findAny(std::initializer_list<const char*> keys,
                                         std::string* found) const {
    for (const char* key : keys)
        if (const std::string* v = find(key)) {
            if (found) *found = key;
            return v;
        }
    return nullptr;
}

const std::string& HeaderFields::require(const std::string& key) const {
    const std::string* v = find(key);
    if (!v)
        fail(ErrorCategory::Input, mPath, ": required ", mStyle.noun, " ",
             mStyle.quoteKeys ? "'" + key + "'" : key, " is missing");
    return *v;
}

void HeaderFields::bad(const std::string& key, const std::string& value,
                       const std::string& problem) const {
    fail(ErrorCategory::Input, mPath, ": ", key, mStyle.separator, value, ": ", problem);
}

int64_t HeaderFields::integer(const std::string& key, const std::string& text) const {
    char* end = nullptr;
    errno = 0;
    const long long v = std::strtoll(text.c_str(), &end, 10);
    if (end == text.c_str() || *end != '\0' || errno == ERANGE)
        bad(key, text, str("'", text, "' is not an integer"));
    return v;
}

double HeaderFields::number(const std::string& key, const std::string& value,
                            const std::string& text, bool allowNan) const {
    char* end = nullptr;
    const double d = std::strtod(text.c_str(), &end);
    const bool ok = allowNan ? !std::isinf(d) : std::isfinite(d);
    if (end == text.c_str() || *end != '\0' || !ok)
        bad(key, value, str("'", text, "' is not a number"));
    return d;
}

std::vector<double> HeaderFields::numbers(const std::string& key, const std::string& value,
                                          size_t count) const {
    std::vector<double> out;
    for (const std::string& w : words(value)) out.push_back(number(key, value, w));
    if (out.size() != count) bad(key, value, str("expected ", count, " numbers"));
    return out;
}

std::vector<int64_t> HeaderFields::integers(const std::string& key, const std::string& value,
                                            size_t count) const {
    std::vector<int64_t> out;
    for (const std::string& w : words(value)) {
        char* end = nullptr;
        errno = 0;
        const long long v = std::strtoll(w.c_str(), &end, 10);
        if (end == w.c_str() || *end != '\0' || errno == ERANGE)
            bad(key, value, str("'", w, "' is not an integer"));
        out.push_back(v);
    }
    if (out.size() != count) bad(key, value, str("expected ", count, " integers"));
    return out;
}

bool HeaderFields::boolean(const std::string& key, const std::string& value) const {
    const std::string v = lower(value);
    if (v == "true" || v == "1" || v == "yes") return true;
    if (v == "false" || v == "0" || v == "no") return false;
    bad(key, value, "expected True or False");
}

DType HeaderFields::dtype(const std::string& key, const std::string& value) const {
    // parseDType reports a usage error (it also parses --dtype); in a header it is bad input.
    try {
        return parseDType(value, str(mPath, ": ", key));
    } catch (const Error& e) {
        throw Error(ErrorCategory::Input, e.message());
    }
}

std::ifstream openHeaderFile(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    if (!in) {
        std::error_code ec;
        if (!std::filesystem::exists(path, ec))
            fail(ErrorCategory::Input, path, ": file not found");
        fail(ErrorCategory::Input, path, ": cannot open the file");
    }
    return in;
}

std::string trim(const std::string& s) {
    const size_t begin = s.find_first_not_of(" \t\r\n");
    if (begin == std::string::npos) return "";
    const size_t end = s.find_last_not_of(" \t\r\n");
    return s.substr(begin, end - begin + 1);
}

std::string lower(std::string s) {
    for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    return s;
}

std::vector<std::string> words(const std::string& s) {
    std::istringstream in(s);
    std::vector<std::string> out;
    for (std::string w; in >> w;) out.push_back(w);
    return out;
}

}  // namespace volcast::rawdetail
