#pragma once
/// @file DicomReader.h
/// DICOM input: finds the image series in files and folders, groups them into volumes and
/// streams one volume as float planes. GDCM parses and decodes (every transfer syntax it
/// supports: implicit/explicit little endian, explicit big endian, deflate, RLE, JPEG
/// baseline/extended/lossless, JPEG-LS, JPEG 2000).
///
/// Geometry (DICOM PS3.3 C.7.6.2), world frame patient LPS in mm (metadata "frame" = "LPS"):
///  - index i runs along a row (ImageOrientationPatient's first vector, spacing PixelSpacing[1]),
///    j down a column (its second vector, spacing PixelSpacing[0]);
///  - slices are ordered by ImagePositionPatient projected on the normal row x column, so k
///    grows along the normal whatever InstanceNumber says; the origin is the first slice's
///    ImagePositionPatient;
///  - the slice step is the vector between successive positions: spacing[2] is its length
///    and direction's third column its unit vector. With gantry tilt or a sheared stack that
///    column is not the normal; the volume is represented exactly, never resampled.
///    SliceThickness and SpacingBetweenSlices are ignored when positions exist.
///  - Each step along the normal must equal the median step, and every position must lie on
///    the line from the first to the last slice, within max(1% of the spacing, 0.01 mm);
///    otherwise openDicom throws naming the files: "non-uniform spacing", "missing slice" (a
///    step of about a whole multiple of the spacing), "duplicate position". The slices of a
///    volume must share PixelSpacing (to 1e-4 relative). Orientations within 1e-3 (direction
///    cosines) count as equal; a series with several orientations or matrix sizes becomes
///    several volumes, and frames of one multi-frame file in different orientations are an
///    error ("mixed orientations").
///  - Without positions (one slice, or a multi-frame file without per-frame positions) the
///    step is SpacingBetweenSlices, else SliceThickness, else 1 mm, along the normal.
///
/// Values: stored values are masked to BitsStored at HighBit and sign-extended when
/// PixelRepresentation is 1 (the header wins over what a codestream declares, as JPEG-LS
/// requires; a JPEG 2000 stream of the other signedness gets a warning); MONOCHROME1 is
/// inverted as (min + max - value) over the stored range (4095 - v for unsigned 12-bit), before
/// rescale; then value = RescaleSlope * v + RescaleIntercept with each slice's (or frame's)
/// own slope and intercept (RT Dose: DoseGridScaling). CT is in HU. Voxels in the
/// PixelPaddingValue [.. PixelPaddingRangeLimit] range (compared with the stored value) all
/// get one value, the padding value rescaled with the first slice's rescale (-3024 for stored
/// -2000 and intercept -1024), reported as VolumeInfo::backgroundHint.
/// VolumeInfo::dtype bounds every value the source produces: the stored type when every slope
/// is 1, every intercept an integer and the rescaled range fits it; else int16 when it fits;
/// 16-bit data whose rescaled extremes overflow int16 (int16 stored with intercept -1024:
/// values below -32768) keeps int16 and saturates, with a warning naming the file when a
/// voxel does; 32-bit data int32 when it fits; any other slope or intercept gives float32.
///
/// Decoding streams: single-frame files are decoded a look-ahead window at a time in parallel
/// (TBB), frames of a multi-frame file one by one with gdcm::ImageRegionReader (big-endian and
/// deflated multi-frame files are decoded whole per window). GDCM's messages go to logVerbose;
/// a GDCM assertion on a malformed file becomes an Error. The JPEG and JPEG 2000 libraries
/// below GDCM still print a few lines to stderr on corrupt or 12-bit JPEG streams.
///
/// Metadata (no patient or study identifiers): modality, manufacturer, manufacturerModel,
/// seriesUid, seriesNumber, seriesDescription, windowCenter, windowWidth, units, orientation
/// (ImageOrientationPatient), frame ("LPS"), transferSyntax, sliceAxisTiltDeg (angle between
/// the slice step and the normal, when not 0), fileCount, and fileListDigest: FNV-1a 64 (hex)
/// over the sorted "name\0size\n" lines of the files (base names, so a moved folder keeps its
/// digest).

#include "converters/VolumeSource.h"

#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace volcast {

/// What scanDicom found of one series with one orientation and matrix size (a multi-frame file
/// without frame positions is one of its own): a volume, or the volumes of a 4D series.
struct DicomSeriesSummary {
    std::string seriesUid;
    std::string seriesNumber;
    std::string description;  ///< SeriesDescription
    std::string modality;
    std::array<int64_t, 3> dims{0, 0, 0};  ///< columns, rows, slices of the (first) volume
                                           ///< (missing slices included only when filled)
    int64_t slices = 0;                    ///< images (files, or frames of multi-frame files)
    std::vector<std::string> files;        ///< in volume, then slice order; each file once
    /// One entry per volume: its key, "temporal position 3" ("" when there is one volume).
    std::vector<std::string> volumeLabels;
    /// What tells the volumes apart ("temporal position", "Philips label type"); empty when
    /// there is one volume.
    std::vector<std::string> splitBy;
    std::string orientation;               ///< ImageOrientationPatient, "1\0\0\0\1\0"
    /// Files of this series that are corrupt or inconsistent ("file: reason"); openDicom
    /// refuses the volume while there are any, unless DicomOptions::skipBadSlices.
    std::vector<std::string> badFiles;
    /// The geometry problem openDicom would report with default options, "" when none
    /// ("volume T: ..." for the first volume of a 4D series that has one).
    std::string problem;
    size_t volumeCount() const { return volumeLabels.empty() ? 1 : volumeLabels.size(); }
};

/// What scanDicom found. Unsupported and non-image objects never stop a conversion.
struct DicomScanResult {
    std::vector<DicomSeriesSummary> volumes;  ///< sorted by series number, then UID
    int64_t files = 0;                        ///< files examined
    int64_t nonDicomFiles = 0;                ///< ignored: not DICOM at all
    int64_t nonImageObjects = 0;              ///< ignored: DICOM without PixelData (SR, RTSTRUCT)
    /// Images volcast does not read, "file: reason" (colour, palette, SEG, float pixels).
    std::vector<std::string> skipped;
    /// Corrupt DICOM files whose series is unknown (these stop openDicom, like badFiles,
    /// unless skipBadSlices) or has no readable image: "file: reason".
    std::vector<std::string> broken;
};

/// Scans files and folders (recursively, in parallel, headers only); groups images by
/// SeriesInstanceUID, then by ImageOrientationPatient and Rows/Columns. Images of a group that
/// share slice positions form several volumes when their tags tell them apart (a 4D series:
/// time points, ASL label and control, echoes, diffusion directions; the rule and the tags are
/// in dicom/VolumeSplit.h and dicom/DicomDetail.h VolumeTag), ordered by those tags. Never
/// throws for bad content (that lands in the result); throws Error(Io) when a path does not
/// exist.
DicomScanResult scanDicom(const std::vector<std::string>& paths);

struct DicomOptions {
    /// SeriesInstanceUID, or an index into DicomScanResult::volumes (as describeDicomScan
    /// numbers them); empty: the only volume found.
    std::string series;
    /// The volume of a 4D series (0 is the first, in the order of its tags); required when the
    /// series has several. A 3D series has volume 0 only.
    std::optional<int64_t> volume;
    /// Leave out bad slices (logWarning names each) instead of failing. Files bad in their
    /// header or truncated are dropped before the geometry checks, so a dropped interior
    /// slice is then a missing slice; a slice whose pixel data fails to decode while streaming
    /// becomes a plane of the fill value (the geometry is fixed by then), with a warning.
    bool skipBadSlices = false;
    /// Missing slices (steps of a whole multiple of the spacing) become planes of the fill
    /// value (backgroundHint when there is padding, else what a stored 0 maps to) instead
    /// of an error. Never interpolated.
    bool fillMissingSlices = false;
    /// Slices decoded ahead in parallel (0: twice the worker threads, at least 4, at most 32;
    /// never more than 256 MiB of planes). Memory is this many planes, however many slices
    /// the series has.
    int lookAheadPlanes = 0;
};

/// Opens one volume for streaming. Throws Error(Input) naming the file and the problem: no
/// images (with the reason of a single unsupported or broken file), several series or groups
/// and none chosen (listing them), bad slices (unless skipBadSlices), geometry problems;
/// Error(Usage) for a 4D series without DicomOptions::volume, or a volume it does not have
/// (saying how many there are); Error(Io) when a path does not exist. A volume of a 4D series
/// has the metadata "volume" = "T of N (4D: LABEL)". readPlanes() throws Error(Input) naming the
/// file whose pixel data cannot be decoded (unless skipBadSlices).
std::unique_ptr<VolumeSource> openDicom(const std::vector<std::string>& paths,
                                        const DicomOptions& options = {});

/// True when a path looks like DICOM input: a folder, or a file with the DICM preamble or a
/// .dcm/.dicom/.ima name (case-insensitive). Reads at most 132 bytes.
bool looksLikeDicom(const std::string& path);

/// True when a file without the DICM preamble starts with DICOM elements: group 0002 or 0008,
/// then an explicit VR, or (implicit VR) a short value and the group's next element, in either
/// byte order (ACR-NEMA files, VTK's `mr.001`). Reads at most 64 bytes.
bool startsWithDataSetElements(const std::string& path);

/// Human-readable table of the volumes (index, UID, series number, modality, dims, slices,
/// description, problems) and counts of what was ignored, for `volcast info DIR` and the
/// "choose a series" error. Ends with a newline.
std::string describeDicomScan(const DicomScanResult& scan);

}  // namespace volcast
