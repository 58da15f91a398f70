#pragma once
/// @file RawReader.h
/// Raw-family inputs: headerless raw (plain or gzip), MetaImage (.mhd/.mha), NRRD
/// (.nrrd/.nhdr) and numbered slice stacks. Each header parser reduces its file to a
/// RawLayout (where the bytes are and how to read them); one streaming reader serves them all.

#include "converters/VolumeSource.h"

#include <optional>

namespace volcast {

enum class RawCompression {
    None,
    Gzip,  ///< gzip member(s) (.gz, NRRD "gzip")
    Zlib,  ///< a bare zlib stream (MetaImage CompressedData = True, .zraw)
};

/// One file holding a run of whole z-planes.
struct RawSegment {
    std::string path;
    uint64_t offsetBytes = 0;  ///< header bytes to skip (after decompression where compressed)
    RawCompression compression = RawCompression::None;
    int64_t planes = 0;        ///< number of z-planes this file holds
    /// Bytes the file holds after the planes (after decompression): the other volumes of a 4D
    /// file. They must be there, exactly; they are not read.
    uint64_t trailingBytes = 0;
};

struct RawLayout {
    VolumeInfo info;
    bool bigEndian = false;
    std::vector<RawSegment> segments;  ///< in z order; their planes add up to info.dims[2]
    /// value = slope * stored + intercept (NIfTI's scl_slope, scl_inter): the file holds
    /// fileDType, and info.dtype, the values' type, is float32.
    struct Rescale {
        double slope = 1, intercept = 0;
        DType fileDType = DType::UInt8;
    };
    std::optional<Rescale> rescale;
    /// The type of the file's values.
    DType fileDType() const { return rescale ? rescale->fileDType : info.dtype; }
};

/// What the command line may say about a raw input (all optional: headers or the file name
/// may say it instead; an explicit option overrides the file name but not a header).
struct RawOptions {
    std::optional<std::array<int64_t, 3>> dims;  ///< --dims WxHxD (WxH for slice stacks)
    std::optional<DType> dtype;                  ///< --dtype
    std::optional<std::array<double, 3>> spacingMm;
    std::optional<bool> bigEndian;               ///< --endian
    std::optional<uint64_t> offsetBytes;         ///< --offset
    std::optional<std::pair<int64_t, int64_t>> sliceRange;  ///< --slice-range FIRST:LAST
    std::string modality;                        ///< --modality
    std::optional<int64_t> volume;               ///< --volume T: the volume of a 4D file
};

/// Opens a raw-family input, choosing the format from the path: .mhd/.mha MetaImage,
/// .nrrd/.nhdr NRRD, .nii/.nii.gz/.hdr NIfTI, a path containing a printf integer conversion
/// ("quarter.%d") a slice stack, anything else headerless raw (gzip detected from its magic bytes,
/// dims and dtype from the options or an Open SciVis name such as "skull_256x256x256_uint8.raw").
/// Validates sizes up front: throws Error(Input) naming the file for a missing, truncated or
/// oversized file, zero or overflowing dims, or an unknown dtype.
std::unique_ptr<VolumeSource> openRawFamily(const std::string& path, const RawOptions& options);

RawLayout parseMetaImage(const std::string& path);
/// NIfTI-1/-2 (.nii, .nii.gz, .hdr/.img): volume @p volume of a 4D file (required when it
/// has several), rescaled by scl_slope/scl_inter, its sform (else qform) in LPS millimetres.
RawLayout parseNifti(const std::string& path, std::optional<int64_t> volume);
/// The header format a file name says (case-insensitive): .mhd/.mha MetaImage, .nrrd/.nhdr
/// NRRD, .nii/.nii.gz/.hdr/.hdr.gz NIfTI; None for anything else (headerless raw, slice stacks).
enum class HeaderFormat { None, MetaImage, Nrrd, Nifti };
HeaderFormat headerFormat(const std::string& path);
RawLayout parseNrrd(const std::string& path);
/// Open SciVis naming convention: "<name>_<W>x<H>x<D>_<dtype>.raw[.gz]"; nullopt if no match.
std::optional<std::pair<std::array<int64_t, 3>, DType>> parseSciVisName(const std::string& path);

/// The streaming reader over a validated layout.
std::unique_ptr<VolumeSource> openRawLayout(RawLayout layout);

/// dims[0]*dims[1]*dims[2], throwing Error(Input) mentioning @p what on zero, negative or
/// overflowing (more than 2^48 voxels) dims.
int64_t checkedVoxelCount(const std::array<int64_t, 3>& dims, const std::string& what);

}  // namespace volcast
