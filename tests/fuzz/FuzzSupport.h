#pragma once
// Shared by the libFuzzer targets: the parsers under test read files, so each input is
// written to a private scratch file first (in /dev/shm when available: no disk wear).

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <unistd.h>

namespace volcast::fuzz {

inline std::filesystem::path scratch(const std::string& name) {
    const std::filesystem::path dir = std::filesystem::exists("/dev/shm") ? "/dev/shm" : "/tmp";
    return dir / ("volcast-fuzz-" + std::to_string(::getpid()) + "-" + name);
}

inline void writeFile(const std::filesystem::path& p, const uint8_t* data, size_t size) {
    std::ofstream out(p, std::ios::binary | std::ios::trunc);
    out.write(reinterpret_cast<const char*>(data), std::streamsize(size));
}

}  // namespace volcast::fuzz
