#pragma once
/// @file DicomDetail.h
/// Private to the DICOM reader: what one file's header says (read with GDCM up to the pixel
/// data) and the decoding of its frames into float planes. Not installed, not for other modules.

#include "converters/VolumeSource.h"

#include <array>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

namespace volcast::dicomdetail {

using Vec3 = std::array<double, 3>;

/// The tags that may tell the volumes of a multi-volume series apart (VolumeSplit.h), in the
/// priority the split tries them. Classic images take them from the data set, enhanced
/// multi-frame images from each frame's functional groups (the data set otherwise):
///  - TemporalPosition: TemporalPositionIdentifier (0020,0100); TemporalPositionIndex
///    (0020,9128) of the FrameContentSequence;
///  - AcquisitionNumber: (0020,0012); FrameAcquisitionNumber (0020,9156);
///  - Echo: EchoNumbers (0018,0086); EffectiveEchoTime (0018,9082) of the MREchoSequence;
///  - BValue: DiffusionBValue (0018,9087), in the MRDiffusionSequence for enhanced images;
///    else Siemens (0019,100C) or GE (0043,1039, first value, less its 10^9 flag);
///  - GradientDirection: DiffusionGradientOrientation (0018,9089); else Siemens (0019,100E);
///  - PhilipsPhase: Philips PhaseNumber (2001,1008) (multi-phase ASL);
///  - PhilipsLabel: Philips label type (2005,1429) (ASL CONTROL and LABEL);
///  - StackId: StackID (0020,9056).
enum class VolumeTag : size_t {
    TemporalPosition,
    AcquisitionNumber,
    Echo,
    BValue,
    GradientDirection,
    PhilipsPhase,
    PhilipsLabel,
    StackId,
    Count
};
/// The name of a volume tag in messages: "temporal position", "b-value", ...
const char* volumeTagName(VolumeTag tag);

/// The per-frame facts (one entry for a single-frame file). Enhanced multi-frame files take
/// them from their per-frame, then shared functional groups, then the top-level data set.
struct FrameInfo {
    std::optional<Vec3> positionMm;                       ///< ImagePositionPatient (LPS, mm)
    std::optional<std::array<double, 6>> orientation;     ///< ImageOrientationPatient
    std::optional<std::array<double, 2>> pixelSpacingMm;  ///< PixelSpacing: row\column spacing
    double slope = 1.0;
    double intercept = 0.0;
    std::string windowCenter;
    std::string windowWidth;
    /// The values of the VolumeTag tags ("" when absent; several values joined by '\\').
    std::array<std::string, size_t(VolumeTag::Count)> volumeTags;
    /// DimensionIndexValues (0020,9157) of an enhanced frame, one entry per dimension.
    std::vector<std::string> dimensionIndex;
};

enum class FileKind {
    NotDicom,     ///< no DICOM preamble or recognisable data set: ignored and counted
    NonImage,     ///< DICOM without PixelData (RTSTRUCT, SR, RTPLAN, ...): ignored and counted
    Unsupported,  ///< an image volcast does not read (colour, SEG, float pixel data, ...)
    Bad,          ///< a DICOM file that is corrupt or inconsistent: a bad slice
    Image,        ///< a greyscale image with everything decodeFrames() needs
};

/// What the scan keeps of one file (no identifying tags).
struct DicomFileHeader {
    FileKind kind = FileKind::NotDicom;
    std::string path;
    std::string reason;  ///< why it is NonImage, Unsupported or Bad ("" otherwise)
    uint64_t fileSize = 0;

    std::string sopClassUid;
    std::string modality;
    std::string seriesUid;
    std::string seriesNumber;
    std::string seriesDescription;
    std::string manufacturer;
    std::string manufacturerModel;
    std::string transferSyntaxUid;
    std::string photometric;
    std::string rescaleType;
    std::string units;  ///< "HU" for CT, DoseUnits for RTDOSE, RescaleType otherwise

    int64_t rows = 0;
    int64_t columns = 0;
    int64_t frames = 1;
    int bitsAllocated = 0;
    int bitsStored = 0;
    int highBit = 0;
    int pixelRepresentation = 0;  ///< 0 unsigned, 1 two's complement
    bool monochrome1 = false;
    std::optional<int64_t> instanceNumber;
    std::optional<int64_t> paddingValue;  ///< PixelPaddingValue (a stored value)
    std::optional<int64_t> paddingLimit;  ///< PixelPaddingRangeLimit (a stored value)
    std::optional<double> spacingBetweenSlicesMm;
    std::optional<double> sliceThicknessMm;
    /// True when every frame has its own position (single frame with ImagePositionPatient,
    /// enhanced per-frame PlanePositionSequence, or RTDOSE GridFrameOffsetVector).
    bool framePositionsKnown = false;
    std::vector<FrameInfo> frameInfo;  ///< frames entries
    /// What each DimensionIndexValues entry indexes: the DimensionIndexPointer (0020,9165) of
    /// the DimensionIndexSequence, "(2005,1429)"; "" when not given.
    std::vector<std::string> dimensionPointers;

    /// Siemens mosaic (ImageType MOSAIC): the stored mosaicRows x mosaicColumns image holds
    /// frames tiles of rows x columns, mosaicGrid per row, left to right, top to bottom; each
    /// tile is a frame with its own position. 0 for ordinary images.
    int64_t mosaicGrid = 0;
    int64_t mosaicRows = 0, mosaicColumns = 0;

    bool encapsulated = false;
    bool bigEndian = false;
    bool deflated = false;

    /// Smallest and largest stored value BitsStored and PixelRepresentation allow.
    int64_t storedMin() const;
    int64_t storedMax() const;
};

/// The values of a multi-valued DICOM string (split at '\\', each trimmed; one "" for "").
std::vector<std::string> splitValues(const std::string& s);
/// A whole string as a finite number.
bool parseDouble(const std::string& s, double& out);

/// Routes gdcm::Trace into our log (verbose, prefixed with the file being read) once per
/// process, so that GDCM's warnings never reach stderr directly. Idempotent, thread-safe.
void installGdcmTrace();

/// Reads one file's header with GDCM (up to, not including, the pixel data value) and
/// classifies it. Never throws for bad content: problems land in kind and reason.
DicomFileHeader readDicomHeader(const std::string& path);

/// How stored values become output values (shared by every frame of a volume).
struct OutputMapping {
    /// Value given to padding voxels (PixelPaddingValue range), one value for the volume.
    double paddingValue = 0.0;
    /// Integer output type: values are rounded results of integer arithmetic and are clamped
    /// to [clampMin, clampMax] (counted as saturated). Float32 output: no clamping.
    bool clamp = false;
    double clampMin = 0.0;
    double clampMax = 0.0;
};

/// Decodes frames @p frames of the image @p h (kind Image) into @p out (one plane of
/// columns * rows floats per frame), applying masking, sign extension, MONOCHROME1
/// inversion, padding and each frame's rescale. Returns the number of clamped voxels.
/// Throws Error(Input) naming the file when GDCM cannot decode it or the result is
/// inconsistent with the header.
int64_t decodeFrames(const DicomFileHeader& h, const std::vector<int64_t>& frames,
                     const std::vector<float*>& out, const OutputMapping& mapping);

/// "Explicit VR Little Endian" etc. for a transfer syntax UID ("" when unknown).
std::string transferSyntaxName(const std::string& uid);

}  // namespace volcast::dicomdetail
