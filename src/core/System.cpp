#include "core/System.h"

#include "core/Error.h"

#include <atomic>
#include <cctype>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <sys/resource.h>
#include <unistd.h>

namespace volcast {
namespace {
volatile std::sig_atomic_t gInterrupted = 0;
extern "C" void onInterrupt(int) { gInterrupted = 1; }
}  // namespace

int64_t peakRssBytes() {
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    return int64_t(usage.ru_maxrss) * 1024;  // Linux reports KiB
}

int64_t currentRssBytes() {
    std::FILE* f = std::fopen("/proc/self/statm", "r");
    if (!f) return 0;
    long pages = 0, resident = 0;
    const int n = std::fscanf(f, "%ld %ld", &pages, &resident);
    std::fclose(f);
    return n == 2 ? int64_t(resident) * sysconf(_SC_PAGESIZE) : 0;
}

int64_t processBytesRead() {
    std::FILE* f = std::fopen("/proc/self/io", "r");
    if (!f) return -1;
    long long rchar = -1;
    char key[64];
    long long value = 0;
    while (std::fscanf(f, "%63s %lld", key, &value) == 2)
        if (std::string(key) == "rchar:") rchar = value;
    std::fclose(f);
    return rchar;
}

void installInterruptHandler() {
    struct sigaction action {};
    action.sa_handler = onInterrupt;
    sigemptyset(&action.sa_mask);
    sigaction(SIGINT, &action, nullptr);
    sigaction(SIGTERM, &action, nullptr);
}

bool interruptRequested() { return gInterrupted != 0; }

void throwIfInterrupted() {
    if (interruptRequested()) fail(ErrorCategory::Interrupted, "interrupted by a signal");
}

std::string formatBytes(int64_t bytes) {
    const char* units[] = {"B", "KiB", "MiB", "GiB", "TiB"};
    double value = double(bytes);
    int unit = 0;
    while (std::fabs(value) >= 1024 && unit < 4) {
        value /= 1024;
        ++unit;
    }
    char buf[32];
    std::snprintf(buf, sizeof buf, unit == 0 ? "%.0f %s" : "%.1f %s", value, units[unit]);
    return buf;
}

int64_t parseBytes(const std::string& text, const std::string& what) {
    size_t pos = 0;
    double value = 0;
    try {
        value = std::stod(text, &pos);
    } catch (const std::exception&) {
        fail(ErrorCategory::Usage, what, ": '", text, "' is not a size (e.g. 64MiB, 2GiB)");
    }
    std::string unit = text.substr(pos);
    for (auto& c : unit) c = char(std::tolower(static_cast<unsigned char>(c)));
    double scale = 0;
    if (unit.empty() || unit == "b") scale = 1;
    else if (unit == "k" || unit == "kib") scale = 1024.0;
    else if (unit == "m" || unit == "mib") scale = 1024.0 * 1024;
    else if (unit == "g" || unit == "gib") scale = 1024.0 * 1024 * 1024;
    else if (unit == "t" || unit == "tib") scale = 1024.0 * 1024 * 1024 * 1024;
    else if (unit == "kb") scale = 1e3;
    else if (unit == "mb") scale = 1e6;
    else if (unit == "gb") scale = 1e9;
    else if (unit == "tb") scale = 1e12;
    else fail(ErrorCategory::Usage, what, ": unknown size unit '", unit, "' in '", text, "'");
    if (!(value >= 0) || value * scale > 9.0e18)
        fail(ErrorCategory::Usage, what, ": size '", text, "' is out of range");
    return int64_t(std::llround(value * scale));
}

}  // namespace volcast
