#include "core/Error.h"

#include <cstdio>
#include <cstdlib>
#include <system_error>

namespace volcast {

const char* toString(ErrorCategory c) {
    switch (c) {
    case ErrorCategory::Usage: return "usage";
    case ErrorCategory::Input: return "input";
    case ErrorCategory::Io: return "io";
    case ErrorCategory::Format: return "format";
    case ErrorCategory::Vulkan: return "vulkan";
    case ErrorCategory::Interrupted: return "interrupted";
    case ErrorCategory::Internal: return "internal";
    }
    return "unknown";
}

namespace {
std::string keySpelling(std::string_view key) {
    return str("option '", key, "'");
}
std::string (*gSpelling)(std::string_view) = keySpelling;
}  // namespace

void ioFail(const std::string& path, std::string_view what, int err) {
    fail(ErrorCategory::Io, path, ": cannot ", what, " (", std::generic_category().message(err),
         ")");
}

std::string optionName(std::string_view key) {
    return gSpelling(key);
}
void setOptionSpelling(std::string (*spell)(std::string_view key)) {
    gSpelling = spell ? spell : keySpelling;
}

namespace detail {
void checkFailed(const char* file, int line, const std::string& what) {
    std::fprintf(stderr, "volcast: internal check failed at %s:%d: %s\n", file, line, what.c_str());
    std::abort();
}
}  // namespace detail

}  // namespace volcast
