#pragma once
/// @file VolumeSplit.h
/// Private to the DICOM reader: how the images of one series, orientation and matrix size
/// form volumes when several of them lie at the same slice position (fMRI time points, ASL
/// control and label, echoes, diffusion directions). Pure: no GDCM, testable on its own.
///
/// The rule: with no two images at one position, all images are one volume. Otherwise the
/// candidates (tags that may tell volumes apart, in priority order) are added to the volume
/// key one at a time; a candidate joins when it separates images at a shared position that
/// the key so far does not, and does not make more volumes than the most images found at one
/// position (so a tag unique to every image splits only a single-position series, a cine, and
/// a function of the position never splits). It
/// stops when no two images of one volume share a position; when the candidates run out
/// first, the series stays one volume and its geometry reports the duplicate position.
/// Volumes are ordered by their key values, component by component: numbers numerically and
/// before text, text lexicographically, so volume 0 is the first time point, echo, b-value.

#include <cstddef>
#include <string>
#include <vector>

namespace volcast::dicomdetail {

/// One tag that may tell volumes apart: its name for messages and its value in each image
/// ("" when absent; several values joined by '\\').
struct VolumeCandidate {
    std::string name;
    std::vector<std::string> values;
};

struct VolumeSplit {
    std::vector<std::string> by;               ///< names of the candidates in the key
    std::vector<std::vector<size_t>> volumes;  ///< image indices of each volume, in key order
    std::vector<std::string> labels;           ///< each volume's key, "temporal position 3"
};

/// Splits images at positions @p positionMm (along the slice normal) into volumes (see the
/// file comment); positions within @p toleranceMm are the same. Every candidate has one
/// value per image.
VolumeSplit splitVolumes(const std::vector<double>& positionMm,
                         const std::vector<VolumeCandidate>& candidates, double toleranceMm);

/// The total order of key values used to sort volumes (see the file comment): -1, 0 or 1.
int compareKeyValues(const std::string& a, const std::string& b);

}  // namespace volcast::dicomdetail
