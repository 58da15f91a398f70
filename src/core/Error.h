#pragma once
/// @file Error.h
/// The one error type of volcast, and CHECK macros for broken invariants.
///
/// Recoverable problems (bad input, I/O failures, bad options) throw volcast::Error with a
/// category and a message that names the file, grid, brick or option concerned. Broken
/// invariants are programming errors: CHECK_* prints both operands and aborts.

#include <cstdint>
#include <exception>
#include <sstream>
#include <string>
#include <string_view>
#include <utility>

namespace volcast {

enum class ErrorCategory {
    Usage,        ///< bad command line or option value
    Input,        ///< malformed or unsupported input data
    Io,           ///< the operating system refused a read or write
    Format,       ///< a volcast store or file is corrupt or of an unknown version
    Vulkan,       ///< a Vulkan call failed (vkResult is set)
    Interrupted,  ///< the user interrupted the work (SIGINT/SIGTERM)
    Internal,
};

const char* toString(ErrorCategory c);

class Error : public std::exception {
public:
    Error(ErrorCategory category, std::string message, int32_t vkResult = 0)
        : mCategory(category), mMessage(std::move(message)), mVkResult(vkResult) {}

    ErrorCategory category() const noexcept { return mCategory; }
    const std::string& message() const noexcept { return mMessage; }
    /// The VkResult of a failed Vulkan call (0 otherwise); kept as int to keep Vulkan out.
    int32_t vkResult() const noexcept { return mVkResult; }
    const char* what() const noexcept override { return mMessage.c_str(); }

private:
    ErrorCategory mCategory;
    std::string mMessage;
    int32_t mVkResult;
};

namespace detail {
inline void appendAll(std::ostringstream&) {}
template <typename T, typename... Rest>
void appendAll(std::ostringstream& os, const T& first, const Rest&... rest) {
    os << first;
    appendAll(os, rest...);
}
[[noreturn]] void checkFailed(const char* file, int line, const std::string& what);
}  // namespace detail

/// Concatenate anything streamable into a string: str("dims ", x, "x", y).
template <typename... Args>
std::string str(const Args&... args) {
    std::ostringstream os;
    detail::appendAll(os, args...);
    return os.str();
}

/// How a message names an option of the library (the settings and conversion options that
/// every front end exposes): by its key, e.g. "skip-bad-slices", spelt the way the front end in
/// use spells it. The default is "option 'skip-bad-slices'"; the command line sets
/// "--skip-bad-slices" once at start-up, so that library messages never hard-code a flag.
std::string optionName(std::string_view key);
void setOptionSpelling(std::string (*spell)(std::string_view key));

/// Throw Error(Io) "PATH: cannot WHAT (the system's message for errno @p err)".
[[noreturn]] void ioFail(const std::string& path, std::string_view what, int err);

/// Throw an Error of the given category with a message built from the arguments.
template <typename... Args>
[[noreturn]] void fail(ErrorCategory category, const Args&... args) {
    throw Error(category, str(args...));
}

}  // namespace volcast

#define VOLCAST_CHECK_OP(a, b, op)                                                           \
    do {                                                                                     \
        const auto& va_ = (a);                                                               \
        const auto& vb_ = (b);                                                               \
        if (!(va_ op vb_))                                                                   \
            ::volcast::detail::checkFailed(__FILE__, __LINE__,                               \
                ::volcast::str(#a " " #op " " #b " (", va_, " vs ", vb_, ")"));              \
    } while (false)

#define CHECK(x)                                                                             \
    do {                                                                                     \
        if (!(x)) ::volcast::detail::checkFailed(__FILE__, __LINE__, #x);                   \
    } while (false)
#define CHECK_EQ(a, b) VOLCAST_CHECK_OP(a, b, ==)
#define CHECK_NE(a, b) VOLCAST_CHECK_OP(a, b, !=)
#define CHECK_LT(a, b) VOLCAST_CHECK_OP(a, b, <)
#define CHECK_LE(a, b) VOLCAST_CHECK_OP(a, b, <=)
#define CHECK_GT(a, b) VOLCAST_CHECK_OP(a, b, >)
#define CHECK_GE(a, b) VOLCAST_CHECK_OP(a, b, >=)
