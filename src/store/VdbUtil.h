#pragma once
/// @file VdbUtil.h
/// OpenVDB helpers private to src/volume (nothing outside this module includes OpenVDB).

#include "store/Manifest.h"

#include <openvdb/openvdb.h>

#include <mutex>

namespace volcast::store::vdb {

/// openvdb::initialize() once per process (it registers grid types; thread-safe).
inline void initOnce() {
    static std::once_flag flag;
    std::call_once(flag, [] { openvdb::initialize(); });
}

/// The level's index-to-world transform as an OpenVDB affine map.
inline openvdb::math::Transform::Ptr levelTransform(const std::array<double, 16>& m) {
    // OpenVDB multiplies row vectors (p * M), so our column-vector matrix goes in transposed.
    openvdb::math::Mat4d mat;
    for (int r = 0; r < 4; ++r)
        for (int c = 0; c < 4; ++c) mat(c, r) = m[r * 4 + c];
    return openvdb::math::Transform::createLinearTransform(mat);
}

inline openvdb::Coord brickOrigin(const Index3& brick, int brickSize) {
    return openvdb::Coord(int(brick[0] * brickSize), int(brick[1] * brickSize),
                          int(brick[2] * brickSize));
}

}  // namespace volcast::store::vdb
