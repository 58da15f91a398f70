#pragma once
/// @file Manifest.h
/// The store's manifest.json: everything about a store except its voxels. Documented field by
/// field in docs/store-format.md; FORMAT_VERSION changes when it does.

#include "store/Integrity.h"
#include "store/StoreSchema.h"

#include <filesystem>
#include <map>
#include <optional>

namespace volcast::store {

struct Histogram {
    double min = 0, max = 0;      ///< range covered by the bins (the density value range)
    std::vector<int64_t> counts;  ///< equal-width bins over [min, max], all voxels counted
};

struct LevelInfo {
    LevelLayout layout;
    std::array<double, 3> spacingMm{};
    std::array<double, 16> indexToWorld{};  ///< row-major 4x4 affine, voxel centres
    int64_t activeVoxels = 0;               ///< density voxels that are not background
    int64_t nonEmptyBricks = 0;
    std::vector<Index3> chunkFiles;  ///< chunks that exist (others hold no brick)
    std::array<double, 2> gradientMagnitudeRange{0, 0};
    /// Percentiles 0, 1, ..., 100 of the gradient magnitude of the voxels that are not
    /// background (within 9%, MagnitudeHistogram.h); empty in stores written without them.
    std::vector<double> gradientMagnitudePercentiles;
    /// The median gradient magnitude: in a scan most voxels lie inside tissue or air, where
    /// the gradient is noise, so this is the gradient scale of the noise. 0 when unknown.
    double gradientMagnitudeMedian() const {
        return gradientMagnitudePercentiles.size() == 101 ? gradientMagnitudePercentiles[50] : 0.0;
    }
};

struct StoreManifest {
    int formatVersion = FORMAT_VERSION;
    int brickSize = 32;
    Index3 chunkBricks{4, 4, 1};
    std::vector<Channel> channels;  ///< density[, gradient] (format 1: also gradient_magnitude)
    std::string gradientEstimator;  ///< "cd6" | "cd27" | "adaptive"
    /// The level-0 noise standard deviation the adaptive estimator used (0 otherwise); level l
    /// used sigma / sqrt(8)^l, white noise averaged by the 2x2x2 pyramid filter.
    double gradientNoiseSigma = 0;
    std::string gradientBoundary = "one-sided differences at the faces";
    std::string downsampling = "2x2x2 box, edge replicated";
    std::string compression = "blosc";  ///< chunk files: "blosc" | "zip" | "none"
    std::optional<double> background;   ///< density of inactive voxels; none = dense
    /// Source values in [lo, hi] that were stored as the background (lossy on purpose; lo may be
    /// -infinity); none when only exact background values are inactive.
    std::optional<std::array<double, 2>> backgroundRange;
    int64_t backgroundRangeVoxels = 0;  ///< how many voxels that replaced
    std::string nanPolicy;              ///< "error" | "background"
    int64_t nanVoxelsReplaced = 0;
    bool densityExactInFloat = true;  ///< false: source values were rounded to float32
    // Geometry of level 0.
    Index3 dims{};
    std::array<double, 3> spacingMm{1, 1, 1};
    std::array<double, 3> originMm{0, 0, 0};
    std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1};
    // Provenance and value facts.
    std::string source, sourceFormat, sourceDType, modality, units;
    std::array<double, 2> valueRange{0, 0};
    std::map<std::string, std::string> metadata;  ///< source facts (DICOM tags, ...)
    Histogram histogram;
    std::vector<LevelInfo> levels;
    /// Size and checksum of every file of the store but the manifest, by path relative to the
    /// store ("summary.vdb", "L0/c_1_2_0.vdb"). Empty in format 1, which had none.
    std::map<std::string, FileDigest> files;

    /// The recorded digest of file @p relativePath; null when the store records none.
    const FileDigest* digest(const std::string& relativePath) const;
    /// Whether the store stores @p c.
    bool storesChannel(Channel c) const;
    /// Whether StoreReader reads @p c: a stored channel, or the gradient magnitude derived from
    /// a stored gradient.
    bool hasChannel(Channel c) const;
};

/// Percentiles 0, 1, ..., 100 of the values @p h counted, each bin's values taken as spread
/// evenly over it (so within a bin width of the exact ones); zeros when it counted none.
std::vector<double> percentiles(const Histogram& h);

/// Index-to-world 4x4 (row-major) of level @p level: direction * diag(spacing * 2^level),
/// translated by origin plus the half-voxel shift of the level (see StoreSchema.h).
std::array<double, 16> levelIndexToWorld(const StoreManifest& m, int level);

/// Writes @p m as JSON to @p path. Throws Error(Io) naming the path.
void writeManifest(const StoreManifest& m, const std::filesystem::path& path);
/// Reads and validates a manifest. Throws Error(Format) naming the path and the field for bad
/// JSON, a missing or mistyped field, another format or a newer version.
StoreManifest readManifest(const std::filesystem::path& path);
/// The manifest as a JSON string (for volcast info --json).
std::string manifestJson(const StoreManifest& m, bool withChunks);

}  // namespace volcast::store
