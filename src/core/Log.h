#pragma once
/// @file Log.h
/// Messages to stderr with a verbosity switch: --quiet silences info, -v enables verbose.

#include "core/Error.h"

namespace volcast {

enum class Verbosity { Quiet = 0, Normal = 1, Verbose = 2 };

void setVerbosity(Verbosity v);
Verbosity verbosity();

/// One line to stderr, prefixed "volcast: ", unless quiet.
void logInfo(const std::string& message);
/// One line to stderr, only with -v.
void logVerbose(const std::string& message);
/// One line to stderr, prefixed "volcast: warning: ", always shown (even with --quiet).
void logWarning(const std::string& message);

}  // namespace volcast
