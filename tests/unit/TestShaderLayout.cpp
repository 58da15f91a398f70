// The uniform block shared by shaders/raycast.comp and C++ (shaders/include/Shared.h): every
// member's offset as glslang lays it out (std140 reflection, generated at build time) must be
// the C++ offsetof, and the sizes must agree.
#include "include/Shared.h"

#include <gtest/gtest.h>

#include <cstddef>
#include <fstream>
#include <map>
#include <regex>
#include <string>

using volcast::gpu::RenderParams;

namespace {
std::map<std::string, long> reflectedOffsets(long& blockSize) {
    std::ifstream in(VOLCAST_SHADER_REFLECTION);
    EXPECT_TRUE(in) << VOLCAST_SHADER_REFLECTION;
    std::map<std::string, long> offsets;
    const std::regex member(R"(^P\.(\w+): offset (\d+),)");
    const std::regex block(R"(^Params: offset -1, type \w+, size (\d+),)");
    std::string line;
    std::smatch m;
    while (std::getline(in, line)) {
        if (std::regex_search(line, m, member)) offsets[m[1]] = std::stol(m[2]);
        if (std::regex_search(line, m, block)) blockSize = std::stol(m[1]);
    }
    return offsets;
}
}  // namespace

TEST(ShaderLayout, RenderParamsMatchesGlslFieldByField) {
    static_assert(sizeof(RenderParams) % 16 == 0);
    long blockSize = -1;
    const auto offsets = reflectedOffsets(blockSize);
#define VOLCAST_FIELD(name) {#name, long(offsetof(RenderParams, name))}
    const std::map<std::string, long> cpp = {
        VOLCAST_FIELD(eye),           VOLCAST_FIELD(forward),       VOLCAST_FIELD(right),
        VOLCAST_FIELD(up),            VOLCAST_FIELD(indexToWorldT0), VOLCAST_FIELD(indexToWorldT1),
        VOLCAST_FIELD(indexToWorldT2), VOLCAST_FIELD(dims),         VOLCAST_FIELD(bricks),
        VOLCAST_FIELD(slots),         VOLCAST_FIELD(atlasScale),    VOLCAST_FIELD(background),
        VOLCAST_FIELD(tfDomain),      VOLCAST_FIELD(tfParams),      VOLCAST_FIELD(table2D),
        VOLCAST_FIELD(curvature),     VOLCAST_FIELD(curvatureFlat),     VOLCAST_FIELD(shading),       VOLCAST_FIELD(misc),
        VOLCAST_FIELD(modes),         VOLCAST_FIELD(image),         VOLCAST_FIELD(stream),
        VOLCAST_FIELD(sampling),
        VOLCAST_FIELD(sphereInverse0), VOLCAST_FIELD(sphereInverse1), VOLCAST_FIELD(sphereInverse2),
        VOLCAST_FIELD(sphereDirections),
    };
#undef VOLCAST_FIELD
    // Every member the shader uses is reflected (an unused one would be optimised away and
    // missing here: then the check below names it).
    for (const auto& [name, offset] : cpp) {
        auto it = offsets.find(name);
        ASSERT_NE(it, offsets.end()) << "P." << name << " is not in the shader's reflection";
        EXPECT_EQ(it->second, offset) << "P." << name;
    }
    EXPECT_EQ(offsets.size(), cpp.size()) << "the shader has members C++ does not list";
    EXPECT_EQ(blockSize, long(sizeof(RenderParams)));
}
