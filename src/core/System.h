#pragma once
/// @file System.h
/// Process facts and signals: peak memory, interruption, byte sizes for humans.

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

namespace volcast {

/// Peak resident set size of this process since it started, in bytes: VmHWM of
/// /proc/self/status, which belongs to this program's own address space (getrusage's
/// ru_maxrss also holds the resident size of the parent it was forked from).
int64_t peakRssBytes();
/// Current resident set size in bytes (/proc/self/statm), 0 where unknown.
int64_t currentRssBytes();

/// Bytes this process has read through read(2) and friends so far (/proc/self/io rchar),
/// page-cache hits included; -1 where unknown. Used to show that reads follow the request.
int64_t processBytesRead();

/// Installs SIGINT/SIGTERM handlers that set a flag instead of killing the process, so that
/// long work can stop cleanly and remove its partial output. Idempotent.
void installInterruptHandler();
/// True once SIGINT or SIGTERM arrived.
bool interruptRequested();
/// Throws Error(Interrupted) if interruptRequested().
void throwIfInterrupted();

/// For a host with its own signal handlers (Python): installs the interrupt handler for its
/// lifetime, then puts the host's handlers back and clears the flag. Not nestable.
class InterruptScope {
public:
    InterruptScope();
    ~InterruptScope();
    InterruptScope(const InterruptScope&) = delete;
    InterruptScope& operator=(const InterruptScope&) = delete;
    /// Whether a signal arrived while the scope was open.
    bool interrupted() const { return interruptRequested(); }
};
/// Makes throwIfInterrupted() throw as if a signal had arrived (a host cancelling work).
void requestInterrupt();

/// A child process, measured from outside.
struct ChildRun {
    int status = -1;          ///< as waitpid() reports it
    double wallSeconds = 0;
    double cpuSeconds = 0;    ///< user + system, all its threads
    int64_t peakRssBytes = 0; ///< its own peak resident set size
    bool succeeded() const;   ///< exited with status 0
};

/// Runs @p program with @p args and waits for it; its standard output goes to @p stdoutFile
/// (/dev/null when empty), its standard error is ours. Measured through /usr/bin/time: a
/// child forked from this process would report at least this process's resident size as its
/// own peak (Linux keeps the forked copy's high-water mark across exec, and a benchmark or
/// test process holds hundreds of MiB at times), while time's child is forked from a process
/// of 2 MiB. Throws Error(Usage) when /usr/bin/time is missing, Error(Io) when no child can
/// be started.
ChildRun runMeasured(const std::string& program, const std::vector<std::string>& args,
                     const std::filesystem::path& stdoutFile = {});

/// The machine's physical memory (8 GiB when the system does not say).
int64_t physicalMemoryBytes();

/// "1.5 GiB", "512 MiB", "12 KiB", "100 B".
std::string formatBytes(int64_t bytes);
/// Parses "64MiB", "2GiB", "1.5GB", "4096" (bytes); throws Error(Usage) naming @p what.
int64_t parseBytes(const std::string& text, const std::string& what);

}  // namespace volcast
