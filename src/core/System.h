#pragma once
/// @file System.h
/// Process facts and signals: peak memory, interruption, byte sizes for humans.

#include <cstdint>
#include <string>

namespace volcast {

/// Peak resident set size of this process so far, in bytes (getrusage).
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

/// "1.5 GiB", "512 MiB", "12 KiB", "100 B".
std::string formatBytes(int64_t bytes);
/// Parses "64MiB", "2GiB", "1.5GB", "4096" (bytes); throws Error(Usage) naming @p what.
int64_t parseBytes(const std::string& text, const std::string& what);

}  // namespace volcast
