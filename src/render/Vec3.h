#pragma once
/// @file Vec3.h
/// The few vector operations the renderers need on Vec3d (world or index space, double).

#include <array>
#include <cmath>

namespace volcast {

using Vec3d = std::array<double, 3>;

inline Vec3d add(const Vec3d& a, const Vec3d& b) {
    return {a[0] + b[0], a[1] + b[1], a[2] + b[2]};
}
inline Vec3d sub(const Vec3d& a, const Vec3d& b) {
    return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
inline Vec3d mul(const Vec3d& a, double s) {
    return {a[0] * s, a[1] * s, a[2] * s};
}
inline double dot(const Vec3d& a, const Vec3d& b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
inline Vec3d cross(const Vec3d& a, const Vec3d& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}
inline double length(const Vec3d& a) {
    return std::sqrt(dot(a, a));
}
/// @p a over its length (not finite for a zero vector: callers check their inputs).
inline Vec3d normalize(const Vec3d& a) {
    return mul(a, 1.0 / length(a));
}

}  // namespace volcast
