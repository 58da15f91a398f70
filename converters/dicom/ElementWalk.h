#pragma once
/// @file ElementWalk.h
/// A check of a DICOM file's declared lengths before GDCM reads it. GDCM allocates (and
/// clears) the length an element declares before it reads the value, so a single damaged
/// length makes it allocate up to 4 GiB, for tens of seconds, before the read fails. This walk
/// follows the file's elements, sequences, items and encapsulated pixel data fragments, reading
/// only their tags and lengths, and reports the first length that cannot fit in the bytes that
/// remain of the file or of its enclosing item: then the file is damaged, whatever GDCM would
/// make of it. An element without a valid VR in an explicit-VR data set is read as implicit VR,
/// as GDCM reads it. A deflated data set is walked as it inflates (its size counted first). Where
/// the walk cannot follow a structure (an odd tag or delimiter) it stops without a verdict and
/// GDCM judges the file.

#include <cstdint>
#include <optional>
#include <string>

namespace volcast::dicomdetail {

struct LengthProblem {
    uint64_t offset = 0;  ///< of the element, item or fragment header
    uint16_t group = 0, element = 0;
    uint64_t length = 0;     ///< what it declares
    uint64_t available = 0;  ///< what remains after its header
    bool inflated = false;   ///< offset and sizes are of the inflated data set
};

/// The first impossible length of the file @p path (@p fileSize bytes), if any; @p deflated,
/// when given, says whether its data set is deflated.
std::optional<LengthProblem> findImpossibleLength(const std::string& path, uint64_t fileSize,
                                                  bool* deflated = nullptr);

/// "element (0029,1010) at byte 2842 declares 4026531840 bytes, but 121014 follow".
std::string describe(const LengthProblem& p);

}  // namespace volcast::dicomdetail
