#include "core/System.h"

#include "core/Error.h"

#include <fcntl.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cctype>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>

namespace volcast {
namespace {
volatile std::sig_atomic_t gInterrupted = 0;
extern "C" void onInterrupt(int) { gInterrupted = 1; }
}  // namespace

int64_t peakRssBytes() {
    std::ifstream status("/proc/self/status");
    std::string line;
    while (std::getline(status, line))
        if (line.rfind("VmHWM:", 0) == 0) return int64_t(std::atoll(line.c_str() + 6)) * 1024;
    rusage usage{};
    getrusage(RUSAGE_SELF, &usage);
    return int64_t(usage.ru_maxrss) * 1024;  // Linux reports KiB
}

bool ChildRun::succeeded() const { return WIFEXITED(status) && WEXITSTATUS(status) == 0; }

ChildRun runMeasured(const std::string& program, const std::vector<std::string>& args,
                     const std::filesystem::path& stdoutFile) {
    static const char* const TIME = "/usr/bin/time";
    if (::access(TIME, X_OK) != 0)
        fail(ErrorCategory::Usage, TIME, ": not found; measuring ", program,
             " needs it (apt-get install time; tools/setup.sh installs it)");
    std::string report = (std::filesystem::temp_directory_path() / "volcast-time-XXXXXX").string();
    const int reportFd = ::mkstemp(report.data());
    if (reportFd < 0) ioFail(report, "create", errno);
    ::close(reportFd);
    // Everything the child needs is built before fork(): after it, only async-signal-safe
    // calls (open, dup2, execv, _exit).
    std::vector<std::string> words{TIME, "-f", "%U %S %M", "-o", report, program};
    words.insert(words.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& w : words) argv.push_back(w.data());
    argv.push_back(nullptr);
    const std::string out = stdoutFile.empty() ? std::string("/dev/null") : stdoutFile.string();
    const auto t0 = std::chrono::steady_clock::now();
    const pid_t pid = ::fork();
    if (pid < 0) {
        const int err = errno;
        std::remove(report.c_str());
        fail(ErrorCategory::Io, program, ": cannot start a child process (", std::strerror(err),
             ")");
    }
    if (pid == 0) {
        const int fd = ::open(out.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
        if (fd < 0 || ::dup2(fd, STDOUT_FILENO) < 0) _exit(126);
        ::execv(TIME, argv.data());
        _exit(127);
    }
    ChildRun r;
    while (::waitpid(pid, &r.status, 0) < 0)
        if (errno != EINTR) {
            r.status = -1;
            break;
        }
    r.wallSeconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    // time writes "Command exited with non-zero status N" (or "terminated by signal") first
    // when the child failed: the measurement is the last line.
    std::ifstream in(report);
    std::string line, last;
    while (std::getline(in, line))
        if (!line.empty()) last = line;
    std::istringstream fields(last);
    double user = 0, system = 0;
    int64_t kib = 0;
    if (fields >> user >> system >> kib) {
        r.cpuSeconds = user + system;
        r.peakRssBytes = kib * 1024;
    }
    std::remove(report.c_str());
    return r;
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

void requestInterrupt() {
    gInterrupted = 1;
}

namespace {
struct sigaction gHostInt {
}, gHostTerm{};
}  // namespace

InterruptScope::InterruptScope() {
    gInterrupted = 0;
    struct sigaction action {};
    action.sa_handler = onInterrupt;
    sigemptyset(&action.sa_mask);
    sigaction(SIGINT, &action, &gHostInt);
    sigaction(SIGTERM, &action, &gHostTerm);
}

InterruptScope::~InterruptScope() {
    sigaction(SIGINT, &gHostInt, nullptr);
    sigaction(SIGTERM, &gHostTerm, nullptr);
    gInterrupted = 0;
}

void throwIfInterrupted() {
    if (interruptRequested()) fail(ErrorCategory::Interrupted, "interrupted by a signal");
}

int64_t physicalMemoryBytes() {
    const long pages = sysconf(_SC_PHYS_PAGES), size = sysconf(_SC_PAGE_SIZE);
    return pages > 0 && size > 0 ? int64_t(pages) * int64_t(size) : int64_t(8) << 30;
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
