#pragma once
/// @file Version.h
/// The library's version (the CMake project version), as the binary reports it.

namespace volcast {

/// "MAJOR.MINOR.PATCH" of the libvolcast this code runs against.
const char* version();

}  // namespace volcast
