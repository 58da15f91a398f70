#pragma once
/// @file VolumeSource.h
/// What every reader hands the bricking pipeline: the volume's geometry and its voxels as
/// float planes, read front to back so that a scan larger than RAM streams through.

#include <array>
#include <cstdint>
#include <filesystem>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace volcast {

/// Storage type of the source voxels (what the file holds, before conversion to float).
enum class DType { UInt8, Int8, UInt16, Int16, UInt32, Int32, Float32, Float64 };

/// Size of one voxel of @p t in bytes.
int dtypeSize(DType t);
/// "uint8", "int16", "float32", ...
const char* toString(DType t);
/// Parses "uint8".."float64" and the usual aliases (uchar, short, float, double, ...);
/// throws Error(Usage) naming @p what on an unknown name.
DType parseDType(const std::string& name, const std::string& what);
/// True where every value of @p t converts to float exactly (8/16-bit integers, float32).
bool dtypeExactInFloat(DType t);
/// The smallest and largest value of @p t (+-FLT_MAX and +-DBL_MAX for the float types).
std::array<double, 2> dtypeLimits(DType t);
/// Converts @p count values of type @p type at @p src (their bytes swapped first when
/// @p swapBytes) to float with static_cast<float>.
void convertToFloat(DType type, const uint8_t* src, float* dst, size_t count, bool swapBytes);
/// Whether @p t is an integer type.
inline bool dtypeIsInteger(DType t) {
    return t != DType::Float32 && t != DType::Float64;
}

/// Geometry and provenance of a source volume. Index (i, j, k) has world position (mm)
///     origin + direction * (spacing .* (i, j, k))
/// where direction's columns are the unit directions of the i, j, k axes (row-major 3x3).
/// For DICOM the world frame is patient LPS; for raw-family inputs whatever the header says
/// (identity direction when it says nothing).
struct VolumeInfo {
    std::array<int64_t, 3> dims{0, 0, 0};
    std::array<double, 3> spacingMm{1, 1, 1};
    std::array<double, 3> originMm{0, 0, 0};
    std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1};
    DType dtype = DType::UInt8;
    std::string source;  ///< the path (or description) the user gave, for messages
    /// What the store records of the source: the file or folder names without their
    /// directories (paths carry user and project names). Empty: sourceName({source}).
    std::string name;
    std::string format;    ///< "raw", "raw+gzip", "metaimage", "nrrd", "slices", "dicom", ...
    std::string modality;  ///< "CT", "MR", ... or "" when unknown
    std::string units;     ///< "HU" for CT, "" when unknown
    /// The value the reader gives voxels that hold no data (e.g. DICOM PixelPaddingValue
    /// after rescale); convert makes it the background unless --background says otherwise.
    std::optional<double> backgroundHint;
    /// Non-identifying facts kept in the store's manifest ("manufacturer", "seriesUid",
    /// "windowCenter", ...): string keys and values.
    std::map<std::string, std::string> metadata;
};

/// Sets @p info's modality to @p modality (--modality, upper-cased) and its units to HU for
/// CT; nothing when @p modality is empty.
void applyModality(VolumeInfo& info, const std::string& modality);

/// The names of @p paths without their directories ("scans/head/" is "head"), comma-separated.
inline std::string sourceName(const std::vector<std::string>& paths) {
    std::string out;
    for (std::filesystem::path p : paths) {
        while (!p.empty() && !p.has_filename() && p.has_parent_path() && p != p.root_path())
            p = p.parent_path();
        out += (out.empty() ? "" : ", ") + p.filename().string();
    }
    return out;
}

/// A reader of one volume. planes are x-fastest, then y: value(i, j) = plane[j * dims[0] + i].
class VolumeSource {
public:
    virtual ~VolumeSource() = default;
    virtual const VolumeInfo& info() const = 0;
    /// Reads the next @p count z-planes (in increasing z) into @p out, which holds
    /// count * dims[0] * dims[1] floats, converting each voxel with static_cast<float>.
    /// Throws Error(Input) naming the file when data is missing or corrupt.
    virtual void readPlanes(int64_t count, float* out) = 0;
    /// Index of the next plane readPlanes() returns.
    virtual int64_t nextPlane() const = 0;
    /// Starts again from plane 0 (a second pass, e.g. for the value range of float data).
    virtual void rewind() = 0;
    /// The planes read next are [first, end) (0 <= first <= end <= dims[2]), so that a process
    /// reads only its own slabs: @p first becomes the next plane, and readers that read ahead
    /// stop before @p end (a damaged slice past it is not this process's). rewind() selects
    /// every plane again. This default reads and drops the planes before @p first; readers that
    /// can jump (uncompressed files, one file or page per slice) override it.
    virtual void selectPlanes(int64_t first, int64_t end);

protected:
    /// Error(Internal) unless 0 <= first <= end <= dims[2]: what every selectPlanes() checks.
    void checkSelection(int64_t first, int64_t end) const;
};

}  // namespace volcast
