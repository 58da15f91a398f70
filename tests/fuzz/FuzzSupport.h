#pragma once
// Shared by the libFuzzer targets: the parsers under test read files, so each input is
// written to a private scratch file first (in /dev/shm when available: no disk wear).

#include "converters/VolumeSource.h"

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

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

/// Reads the first planes of @p source when they are small (the size checks at open and the
/// converter's budget bound the rest), as the converter would.
inline void readFirstPlanes(VolumeSource& source) {
    const auto& dims = source.info().dims;
    const int64_t plane = dims[0] * dims[1];
    if (plane <= 0 || plane > (int64_t(1) << 20)) return;
    std::vector<float> buffer(static_cast<size_t>(plane));
    for (int64_t z = 0; z < std::min<int64_t>(dims[2], 4); ++z) source.readPlanes(1, buffer.data());
}

}  // namespace volcast::fuzz
