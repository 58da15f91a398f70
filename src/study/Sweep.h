#pragma once
/// @file Sweep.h
/// `volcast bench sweep`: run time against error for every setting that trades one for the
/// other. One factor at a time is varied from a baseline (step 0.5 voxel,
/// dynamic-cd6 d = 1, in-shader trilinear filtering, r32f atlas, opacity correction on, early
/// termination at 0.99, level 0, 32^3 bricks); each variant is timed on the GPU (median and
/// spread of repeated frames after a warm-up frame, all bricks resident) and compared with one
/// high-quality reference per dataset: the double-precision CPU reference at a very small step
/// (1/16 voxel; 1/8 with --quick), no early termination, with the most accurate gradient of
/// the estimator study (the adaptive estimator, precomputed) for the synthetic datasets, or
/// the store's own precomputed gradient (else dynamic-cd6) for a user's store. Images are
/// compared in linear float RGBA: RMSE, PSNR, max abs error and SSIM.
///
/// Outputs in the output folder: sweep.csv and sweep.json (every point, the Pareto front
/// marked), per dataset reference-<dataset>.png/.exr, worst-<dataset>.png (the variant with the
/// largest RMSE), pareto-<dataset>.png (error against time, log-log, the Pareto front drawn)
/// with its gnuplot script and data, and command.txt (the command that produced them).

#include "render/Image.h"

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace volcast::vk {
class Context;
}

namespace volcast::study {

struct SweepOptions {
    bool quick = false;                ///< a small sweep that finishes in about a minute
    std::filesystem::path out;         ///< output folder (written whole, or not at all)
    bool force = false;                ///< replace an existing output folder
    std::filesystem::path scratch;     ///< where the synthetic stores are converted
    std::optional<std::filesystem::path> store;  ///< a user's store instead of the synthetic set
    std::string tfJson;                ///< with store: the TF (JSON text); empty: a default ramp
    int imageSize = 0;                 ///< 0: 128 (quick), 256
    int volumeSize = 0;                ///< 0: 64 (quick), 128
    int repeats = 0;                   ///< timed frames per variant; 0: 3 (quick), 7
    double referenceStep = 0;          ///< 0: 1/8 (quick), 1/16 voxel
    std::string device;                ///< Vulkan device choice
    std::string command;               ///< recorded in command.txt and the plots
};

struct SweepPoint {
    std::string dataset, factor, value;  ///< e.g. "marschner-lobb-64", "step", "0.25"
    double medianMs = 0, minMs = 0, maxMs = 0;  ///< frame time over the repeats
    double medianGpuMs = 0;                     ///< GPU time (timestamp queries)
    int64_t samples = 0;
    double rmse = 0, psnr = 0, maxAbs = 0, ssim = 0;
    bool baseline = false;
    bool pareto = false;  ///< on its dataset's Pareto front of (medianMs, rmse)
};

/// Marks the points that no other point of the same dataset dominates (at least as fast and
/// at least as accurate, one of them strictly).
void markParetoFront(std::vector<SweepPoint>& points);

struct SweepResult {
    std::vector<SweepPoint> points;
    std::string device;
    std::vector<std::filesystem::path> written;  ///< every output file
    bool plotted = false;                         ///< gnuplot was found and ran
};

/// Runs the sweep and writes its outputs (see the file comment). Renders on @p context, or on
/// one made for options.device when null.
SweepResult runSweep(const SweepOptions& options, vk::Context* context = nullptr);

}  // namespace volcast::study
