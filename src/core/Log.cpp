#include "core/Log.h"

#include <atomic>
#include <cstdio>
#include <mutex>

namespace volcast {
namespace {
std::atomic<Verbosity> gVerbosity{Verbosity::Normal};
std::mutex gLogMutex;  // keep lines from different threads whole

void emit(const char* prefix, const std::string& message) {
    std::lock_guard<std::mutex> lock(gLogMutex);
    std::fprintf(stderr, "%s%s\n", prefix, message.c_str());
}
}  // namespace

void setVerbosity(Verbosity v) { gVerbosity = v; }
Verbosity verbosity() { return gVerbosity; }

void logInfo(const std::string& message) {
    if (gVerbosity >= Verbosity::Normal) emit("volcast: ", message);
}
void logVerbose(const std::string& message) {
    if (gVerbosity >= Verbosity::Verbose) emit("volcast: ", message);
}
void logWarning(const std::string& message) { emit("volcast: warning: ", message); }

}  // namespace volcast
