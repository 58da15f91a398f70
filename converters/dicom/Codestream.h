#pragma once
/// @file Codestream.h
/// A check of the image size that each compressed frame (JPEG, JPEG-LS, JPEG 2000) declares in
/// its own header before GDCM decodes it. GDCM sizes its buffers from the DICOM header and
/// writes what the codec decodes into them: a JPEG 2000 stream larger than Rows x Columns made
/// GDCM's region reader write past its buffer (libFuzzer, ASan: a heap overflow in
/// JPEG2000Codec::DecodeByStreamsCommon), and one of more bits than BitsAllocated, or of more
/// components, would do the same. Only frames whose codestream matches the header reach GDCM.

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>

namespace volcast::dicomdetail {

/// What the DICOM header says each frame holds.
struct FrameShape {
    int64_t columns = 0, rows = 0;
    int components = 1;
    int bitsAllocated = 16;
};

/// Why the first fragment of a frame, @p data (its first @p size bytes), declares an image
/// other than @p shape for the transfer syntax @p transferSyntaxUid; nothing when it matches,
/// when the syntax is not a JPEG family one, or when @p data starts no codestream (a later
/// fragment of a frame).
std::optional<std::string> codestreamProblem(const uint8_t* data, size_t size,
                                             const std::string& transferSyntaxUid,
                                             const FrameShape& shape);

/// Whether @p transferSyntaxUid is JPEG, JPEG-LS or JPEG 2000.
bool isJpegFamily(const std::string& transferSyntaxUid);

}  // namespace volcast::dicomdetail
