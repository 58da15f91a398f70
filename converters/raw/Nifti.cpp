// NIfTI-1 and NIfTI-2 (.nii, .nii.gz, .hdr/.img), header through nifticlib, data through the
// raw family's streaming reader.

#include "converters/raw/RawReader.h"

#include "core/Error.h"

#include <nifti2_io.h>

#include <cmath>
#include <cstdlib>
#include <memory>
#include <mutex>

namespace volcast {

namespace {

struct NiftiFree {
    void operator()(nifti_image* nim) const { nifti_image_free(nim); }
};

/// The header of @p path as nifticlib reads it: only the header (no extensions, no data), in
/// native order, with the file's byte order in byteorder. nifticlib's own check is off: it
/// prints to stderr, judges a big-endian header before swapping it, and returns the header
/// anyway; the checks here and in parseNifti decide.
std::unique_ptr<nifti_image, NiftiFree> readHeader(const std::string& path) {
    static std::once_flag quiet;
    std::call_once(quiet, [] { nifti_set_debug_level(0); });  // errors are ours to report
    int version = -1;
    std::unique_ptr<void, decltype(&std::free)> header(
        nifti_read_header(path.c_str(), &version, /*check=*/0), &std::free);
    if (!header) fail(ErrorCategory::Input, path, ": not a valid NIfTI header (truncated?)");
    // 0: ANALYZE 7.5, 1: NIfTI-1, 2: NIfTI-2; -1: sizeof_hdr is none of 348 and 540.
    if (version < 0 || version > 2)
        fail(ErrorCategory::Input, path,
             ": not a valid NIfTI header (sizeof_hdr is neither 348 nor 540)");
    // nifticlib prints rather than returns why it cannot convert a rank or a datatype: they
    // are checked first, in either byte order (the header is as the file stores it; the
    // conversion swaps it).
    const bool two = version == 2;
    const auto* h1 = static_cast<const nifti_1_header*>(header.get());
    const auto* h2 = static_cast<const nifti_2_header*>(header.get());
    const int64_t stored = two ? h2->dim[0] : h1->dim[0];
    const bool swap = stored < 1 || stored > 7;
    const int64_t rank = !swap ? stored
                         : two ? int64_t(__builtin_bswap64(uint64_t(stored)))
                               : int64_t(int16_t(__builtin_bswap16(uint16_t(stored))));
    if (rank < 1 || rank > 7)
        fail(ErrorCategory::Input, path, ": not a valid NIfTI header (dim[0] is ", stored,
             ", not 1..7 in either byte order)");
    const int16_t type = two ? h2->datatype : h1->datatype;
    const int datatype = swap ? int16_t(__builtin_bswap16(uint16_t(type))) : type;
    if (!nifti_is_valid_datatype(datatype))
        fail(ErrorCategory::Input, path, ": not a valid NIfTI header (datatype ", datatype,
             " is none of NIfTI's)");
    nifti_image* nim =
        version == 2
            ? nifti_convert_n2hdr2nim(*static_cast<nifti_2_header*>(header.get()), path.c_str())
            : nifti_convert_n1hdr2nim(*static_cast<nifti_1_header*>(header.get()), path.c_str());
    if (!nim) fail(ErrorCategory::Input, path, ": NIfTI header could not be interpreted");
    return std::unique_ptr<nifti_image, NiftiFree>(nim);
}

DType niftiDType(const nifti_image& nim, const std::string& path) {
    switch (nim.datatype) {
        case DT_UINT8:
            return DType::UInt8;
        case DT_INT8:
            return DType::Int8;
        case DT_UINT16:
            return DType::UInt16;
        case DT_INT16:
            return DType::Int16;
        case DT_UINT32:
            return DType::UInt32;
        case DT_INT32:
            return DType::Int32;
        case DT_FLOAT32:
            return DType::Float32;
        case DT_FLOAT64:
            return DType::Float64;
        default:
            fail(ErrorCategory::Input, path, ": NIfTI datatype ",
                 nifti_datatype_string(nim.datatype), " (", nim.datatype,
                 ") is not a supported scalar type (uint8..uint32, int8..int32, "
                 "float32, float64)");
    }
}

/// Millimetres per spatial unit of xyzt_units (unknown: millimetres, as nibabel assumes).
double mmPerUnit(int units) {
    switch (units) {
        case NIFTI_UNITS_METER:
            return 1000.0;
        case NIFTI_UNITS_MICRON:
            return 0.001;
        default:
            return 1.0;
    }
}

/// Voxel (i, j, k) to world (mm, LPS) from the sform when set, else the qform, else the
/// voxel sizes (NIfTI's method 1), in the store's terms: origin, unit direction columns and
/// spacings. NIfTI's world is RAS: x and y change sign.
void applyTransform(const nifti_image& nim, VolumeInfo& info, const std::string& path) {
    const nifti_dmat44* m = nim.sform_code > 0   ? &nim.sto_xyz
                            : nim.qform_code > 0 ? &nim.qto_xyz
                                                 : nullptr;
    const double unit = mmPerUnit(XYZT_TO_SPACE(nim.xyz_units));
    const double sign[3] = {-1.0, -1.0, 1.0};
    const double pixdim[3] = {nim.dx, nim.dy, nim.dz};
    for (int c = 0; c < 3; ++c) {
        double column[3];
        for (int r = 0; r < 3; ++r)
            column[r] = m ? sign[r] * m->m[r][c] * unit
                          : (r == c ? sign[r] * std::fabs(pixdim[c]) * unit : 0.0);
        const double length =
            std::sqrt(column[0] * column[0] + column[1] * column[1] + column[2] * column[2]);
        if (!(length > 0) || !std::isfinite(length))
            fail(ErrorCategory::Input, path, ": NIfTI ", nim.sform_code > 0 ? "sform" : "qform",
                 " axis ", c, " has no length (voxel size ", pixdim[c], ")");
        info.spacingMm[size_t(c)] = length;
        for (int r = 0; r < 3; ++r) info.direction[size_t(r * 3 + c)] = column[r] / length;
    }
    for (int r = 0; r < 3; ++r) info.originMm[size_t(r)] = m ? sign[r] * m->m[r][3] * unit : 0.0;
}

}  // namespace

RawLayout parseNifti(const std::string& path, std::optional<int64_t> volume) {
    const auto nim = readHeader(path);
    RawLayout layout;
    VolumeInfo& info = layout.info;
    info.source = path;
    info.format = "nifti";
    info.dtype = niftiDType(*nim, path);
    info.dims = {nim->nx, nim->ny, nim->nz};
    for (int d = 5; d <= 7; ++d)
        if (nim->dim[0] >= d && nim->dim[d] > 1)
            fail(ErrorCategory::Input, path, ": NIfTI dimension ", d, " has ", nim->dim[d],
                 " entries: only 3D volumes and 4D series are read");
    const int64_t volumes = nim->dim[0] >= 4 ? std::max<int64_t>(nim->nt, 1) : 1;
    const int64_t t = volume.value_or(0);
    if (volumes > 1 && !volume)
        fail(ErrorCategory::Usage, path, ": a 4D NIfTI of ", volumes, " volumes of ", nim->nx, "x",
             nim->ny, "x", nim->nz, ": pick one with ", optionName("volume"), " T (0..",
             volumes - 1, ")");
    if (t < 0 || t >= volumes)
        fail(ErrorCategory::Usage, path, ": ", optionName("volume"), " ", t, " is not one of its ",
             volumes, " volumes (0..", volumes - 1, ")");
    const int64_t voxels = checkedVoxelCount(info.dims, path);
    applyTransform(*nim, info, path);
    layout.bigEndian = nim->byteorder == 2;  // MSB_FIRST (nifti1_io.h, not nifti2_io.h)
    // scl_slope 0 means "no scaling" (NIfTI-1 standard); NaN and Inf slopes too, as nibabel.
    const double intercept = std::isfinite(nim->scl_inter) ? nim->scl_inter : 0.0;
    if (std::isfinite(nim->scl_slope) && nim->scl_slope != 0.0 &&
        (nim->scl_slope != 1.0 || intercept != 0.0)) {
        layout.rescale = RawLayout::Rescale{nim->scl_slope, intercept, info.dtype};
        info.dtype = DType::Float32;
        info.metadata["niftiDatatype"] = toString(layout.rescale->fileDType);
        info.metadata["niftiScale"] = str(nim->scl_slope, " * v + ", intercept);
    }
    if (volumes > 1) info.metadata["volume"] = str(t, " of ", volumes, " (4D)");

    RawSegment segment;
    segment.path = nim->iname ? nim->iname : path;
    segment.compression =
        nifti_is_gzfile(segment.path.c_str()) ? RawCompression::Gzip : RawCompression::None;
    const bool twoFiles = nim->nifti_type == NIFTI_FTYPE_ANALYZE ||
                          nim->nifti_type == NIFTI_FTYPE_NIFTI1_2 ||
                          nim->nifti_type == NIFTI_FTYPE_NIFTI2_2;
    if (nim->nifti_type == NIFTI_FTYPE_ASCII)
        fail(ErrorCategory::Input, path, ": ASCII NIfTI is not supported");
    if (twoFiles && !nim->iname)
        fail(ErrorCategory::Input, path, ": its image file (.img or .img.gz) is not found");
    const uint64_t volumeBytes = uint64_t(voxels) * uint64_t(dtypeSize(layout.fileDType()));
    uint64_t before = 0, after = 0;
    if (__builtin_mul_overflow(uint64_t(t), volumeBytes, &before) ||
        __builtin_mul_overflow(uint64_t(volumes - 1 - t), volumeBytes, &after) ||
        __builtin_add_overflow(before, uint64_t(std::max<int64_t>(nim->iname_offset, 0)), &before))
        fail(ErrorCategory::Input, path, ": ", volumes, " volumes of ", volumeBytes,
             " bytes overflow a 64-bit file size");
    segment.offsetBytes = before;
    segment.planes = info.dims[2];
    segment.trailingBytes = after;
    layout.segments.push_back(segment);
    return layout;
}

}  // namespace volcast
