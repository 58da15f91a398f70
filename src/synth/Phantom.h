#pragma once
/// @file Phantom.h
/// Synthetic volumes generated plane by plane (no memory beyond one plane): the 3D Shepp-Logan
/// head phantom in Hounsfield-like units, the Marschner-Lobb test signal with its analytic
/// gradient, and any field given as a function, for tests and benchmarks.

#include "converters/VolumeSource.h"

#include <functional>

namespace volcast::synth {

/// f(i, j, k) at integer voxel indices.
using VoxelFunction = std::function<double(int64_t i, int64_t j, int64_t k)>;

/// A volume of @p info's geometry whose voxel (i, j, k) is f(i, j, k) stored as info.dtype
/// (rounded to nearest and clamped for integer types), read as float like any source.
std::unique_ptr<VolumeSource> makeFunctionSource(VolumeInfo info, VoxelFunction f);
/// The same with identity direction and zero origin.
std::unique_ptr<VolumeSource> makeFunctionSource(const std::array<int64_t, 3>& dims,
                                                 const std::array<double, 3>& spacingMm,
                                                 DType dtype, VoxelFunction f,
                                                 std::string name);

/// The 3D Shepp-Logan phantom (Kak & Slaney's ten ellipsoids) on n^3 voxels spanning 200 mm,
/// as int16 HU = 1000 * (density - 1): air -1000 outside the head (the sparse background),
/// skull 1000, brain 20, ventricles 0, small tumours 10..40. Each voxel averages 2x2x2 point
/// samples (partial-volume edges, like a scanner's).
std::unique_ptr<VolumeSource> makeSheppLogan(int64_t n);
/// The phantom's HU value at normalised coordinates in [-1, 1]^3 (x right, y up, z head-foot).
double sheppLoganHu(double x, double y, double z);

/// Four spheres of values 0.25, 0.5, 0.75 and 1 (radii 0.35, 0.25, 0.2, 0.15 of the half
/// extent, two of them overlapping) on [-1, 1]^3 in float32 over a zero background, with
/// edges smoothed over about a voxel (erf), so that the signal is nearly band-limited and
/// rendering errors are the renderer's, not aliasing of a hard step.
std::unique_ptr<VolumeSource> makeSpheres(int64_t n);
/// The spheres' value at normalised coordinates in [-1, 1]^3 for edges of width @p h (the
/// voxel spacing 2 / (n - 1)), and its analytic gradient (per unit of those coordinates).
double spheres(double x, double y, double z, double h);
std::array<double, 3> spheresGradient(double x, double y, double z, double h);

/// Marschner & Lobb (1994) test signal on [-1, 1]^3, values in [0, 1].
double marschnerLobb(double x, double y, double z, double fM = 6.0, double alpha = 0.25);
/// Its analytic gradient (per unit of the [-1, 1] coordinates).
std::array<double, 3> marschnerLobbGradient(double x, double y, double z, double fM = 6.0,
                                            double alpha = 0.25);
/// The signal sampled on n^3 float32 voxels over [-1, 1]^3 (spacing 2 / (n - 1) "mm").
std::unique_ptr<VolumeSource> makeMarschnerLobb(int64_t n, double fM = 6.0, double alpha = 0.25);

}  // namespace volcast::synth
