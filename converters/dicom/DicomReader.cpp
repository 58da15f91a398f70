// DICOM series: scan (headers in parallel), grouping into volumes, geometry from the standard,
// and the streaming VolumeSource with a parallel look-ahead. Per-file work is in DicomFile.cpp.

#include "converters/dicom/DicomReader.h"
#include "converters/dicom/DicomDetail.h"
#include "converters/dicom/VolumeSplit.h"

#include "core/Error.h"
#include "core/Log.h"

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <map>
#include <numbers>
#include <set>
#include <sstream>

namespace fs = std::filesystem;

namespace volcast {

using namespace dicomdetail;

namespace {

/// Largest difference of direction cosines for two orientations to count as the same.
constexpr double ORIENTATION_TOLERANCE = 1e-3;
/// Slice steps agree when within max(1% of the spacing, 0.01 mm).
constexpr double SPACING_RELATIVE_TOLERANCE = 0.01;
constexpr double SPACING_ABSOLUTE_TOLERANCE_MM = 0.01;
/// PixelSpacing of the slices of one volume must agree to this relative difference.
constexpr double PIXEL_SPACING_TOLERANCE = 1e-4;
constexpr size_t LOOK_AHEAD_BYTES_MAX = size_t(256) << 20;

// --- small vector helpers --------------------------------------------------------------------

Vec3 sub(const Vec3& a, const Vec3& b) {
    return {a[0] - b[0], a[1] - b[1], a[2] - b[2]};
}
Vec3 add(const Vec3& a, const Vec3& b) {
    return {a[0] + b[0], a[1] + b[1], a[2] + b[2]};
}
Vec3 scale(const Vec3& a, double s) {
    return {a[0] * s, a[1] * s, a[2] * s};
}
double dot(const Vec3& a, const Vec3& b) {
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}
double norm(const Vec3& a) {
    return std::sqrt(dot(a, a));
}
Vec3 cross(const Vec3& a, const Vec3& b) {
    return {a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]};
}

std::string joinValues(const double* v, size_t n) {
    std::ostringstream os;
    os << std::setprecision(8);
    for (size_t i = 0; i < n; ++i) os << (i ? "\\" : "") << v[i];
    return os.str();
}

std::string fmt(const Vec3& p) {
    std::ostringstream os;
    os << std::setprecision(6) << "(" << p[0] << ", " << p[1] << ", " << p[2] << ")";
    return os.str();
}

bool sameOrientation(const std::optional<std::array<double, 6>>& a,
                     const std::optional<std::array<double, 6>>& b) {
    if (!a || !b) return !a && !b;
    for (int i = 0; i < 6; ++i)
        if (std::abs((*a)[i] - (*b)[i]) > ORIENTATION_TOLERANCE) return false;
    return true;
}

// --- scan ----------------------------------------------------------------------------------------

/// One slice of a volume: a frame of a file; file -1 is a filled gap.
struct SliceRef {
    int64_t file = -1;  // index into ScanData::headers
    int64_t frame = 0;
};

/// One image group: the images of one series, orientation and matrix size, and the volumes
/// they form (one, unless images share positions; VolumeSplit.h).
struct VolumeGroup {
    std::string seriesUid;
    std::optional<std::array<double, 6>> orientation;
    int64_t rows = 0;
    int64_t columns = 0;
    /// A multi-frame file without frame positions: a group of its own, slices in file order.
    bool framesInFileOrder = false;
    std::vector<size_t> headers;  // indices into ScanData::headers
    std::vector<std::vector<SliceRef>> volumes;
    std::vector<std::string> volumeLabels;  // each volume's key ("" for a single volume)
    std::vector<std::string> splitBy;       // what tells the volumes apart
};

struct ScanData {
    std::vector<DicomFileHeader> headers;
    std::vector<VolumeGroup> groups;  // parallel to result.volumes
    std::map<std::string, std::vector<std::string>> badBySeries;
    std::vector<std::string> unknownSeriesBad;  // broken files that block every volume
    DicomScanResult result;
};

struct Geometry {
    std::array<int64_t, 3> dims{0, 0, 0};
    std::array<double, 3> spacingMm{1, 1, 1};
    std::array<double, 3> originMm{0, 0, 0};
    std::array<double, 9> direction{1, 0, 0, 0, 1, 0, 0, 0, 1};
    std::array<double, 6> orientation{1, 0, 0, 0, 1, 0};
    double tiltDeg = 0.0;
    int64_t filled = 0;
    std::vector<SliceRef> slices;       // in k order
    std::vector<std::string> warnings;  // for openDicom to log
};

void collectFiles(const std::vector<std::string>& paths, std::vector<std::string>& files) {
    for (const std::string& p : paths) {
        std::error_code ec;
        const auto st = fs::status(p, ec);
        if (ec || !fs::exists(st)) fail(ErrorCategory::Io, p, ": no such file or folder");
        if (fs::is_directory(st)) {
            std::vector<std::string> found;
            fs::recursive_directory_iterator it(p, fs::directory_options::skip_permission_denied,
                                                ec);
            if (ec) fail(ErrorCategory::Io, p, ": cannot list the folder (", ec.message(), ")");
            for (; it != fs::recursive_directory_iterator(); it.increment(ec)) {
                if (ec) break;
                std::error_code fec;
                if (it->is_regular_file(fec)) found.push_back(it->path().string());
            }
            std::sort(found.begin(), found.end());
            files.insert(files.end(), found.begin(), found.end());
        } else {
            files.push_back(p);
        }
    }
    std::sort(files.begin(), files.end());
    files.erase(std::unique(files.begin(), files.end()), files.end());
}

std::string label(const ScanData& sd, const SliceRef& s) {
    const DicomFileHeader& h = sd.headers[size_t(s.file)];
    return h.frames > 1 ? str(h.path, " frame ", s.frame + 1) : h.path;
}

/// One image of a volume: a frame of a file, with its position along the slice normal.
struct SliceEntry {
    SliceRef ref;
    const FrameInfo* info;
    double s = 0.0;  // position along the normal
};

std::vector<SliceEntry> sliceEntries(const ScanData& sd, const VolumeGroup& g, size_t volume) {
    std::vector<SliceEntry> entries;
    for (const SliceRef& s : g.volumes[volume])
        entries.push_back({s, &sd.headers[size_t(s.file)].frameInfo[size_t(s.frame)], 0.0});
    return entries;
}

/// In-plane spacing: PixelSpacing is row spacing \ column spacing (PS3.3 10.7.1.3), one for
/// the volume.
void setPixelSpacing(const ScanData& sd, const std::vector<SliceEntry>& entries,
                     const DicomFileHeader& first, Geometry& geo) {
    const auto& ps0 = entries[0].info->pixelSpacingMm;
    for (const SliceEntry& e : entries) {
        const auto& ps = e.info->pixelSpacingMm;
        bool same = bool(ps) == bool(ps0);
        for (int i = 0; same && ps && i < 2; ++i)
            same = std::abs((*ps)[i] - (*ps0)[i]) <= PIXEL_SPACING_TOLERANCE * std::abs((*ps0)[i]);
        if (!same)
            fail(ErrorCategory::Input, label(sd, e.ref), ": PixelSpacing differs from ",
                 label(sd, entries[0].ref), " (", ps ? joinValues(ps->data(), 2) : "none", " vs ",
                 ps0 ? joinValues(ps0->data(), 2) : "none", ")");
    }
    if (ps0) {
        if (!((*ps0)[0] > 0 && (*ps0)[1] > 0))
            fail(ErrorCategory::Input, first.path, ": PixelSpacing ", joinValues(ps0->data(), 2),
                 " is not positive");
        geo.spacingMm[0] = (*ps0)[1];
        geo.spacingMm[1] = (*ps0)[0];
    } else {
        geo.warnings.push_back(str(first.path, ": no PixelSpacing; assuming 1 x 1 mm"));
    }
}

/// The unit row and column vectors of the slices and their normal.
struct SliceFrame {
    Vec3 row;
    Vec3 col;
    Vec3 normal;
};

/// Orientation: one for the volume (frames of a multi-frame file must agree); sets
/// geo.orientation.
SliceFrame sliceFrame(const ScanData& sd, const std::vector<SliceEntry>& entries,
                      const DicomFileHeader& first, Geometry& geo) {
    const auto& iop0 = entries[0].info->orientation;
    for (const SliceEntry& e : entries)
        if (!sameOrientation(e.info->orientation, iop0))
            fail(ErrorCategory::Input, label(sd, e.ref),
                 ": mixed orientations: ImageOrientationPatient ",
                 e.info->orientation ? joinValues(e.info->orientation->data(), 6) : "none",
                 " differs from ", label(sd, entries[0].ref), " (",
                 iop0 ? joinValues(iop0->data(), 6) : "none", ")");
    if (iop0)
        geo.orientation = *iop0;
    else
        geo.warnings.push_back(str(first.path,
                                   ": no ImageOrientationPatient; assuming axial "
                                   "(1\\0\\0\\0\\1\\0)"));
    Vec3 row{geo.orientation[0], geo.orientation[1], geo.orientation[2]};
    Vec3 col{geo.orientation[3], geo.orientation[4], geo.orientation[5]};
    if (norm(row) < 0.5 || norm(col) < 0.5 ||
        std::abs(dot(row, col)) > 0.01 * norm(row) * norm(col))
        fail(ErrorCategory::Input, first.path, ": ImageOrientationPatient ",
             joinValues(geo.orientation.data(), 6), " is not two orthogonal unit vectors");
    row = scale(row, 1.0 / norm(row));
    col = scale(col, 1.0 / norm(col));
    const Vec3 normal = scale(cross(row, col), 1.0 / norm(cross(row, col)));
    return {row, col, normal};
}

/// The slice axis: the step vector between slices (mm) and the first slice's position.
struct SliceAxis {
    Vec3 step;
    Vec3 origin;
};

/// No positions to measure the step from: the header's slice spacing, along the normal, with
/// the slices in file order.
SliceAxis axisFromHeader(const std::vector<SliceEntry>& entries, const DicomFileHeader& first,
                         const Vec3& normal, Geometry& geo) {
    double dz = 1.0;
    if (first.spacingBetweenSlicesMm && *first.spacingBetweenSlicesMm > 0)
        dz = *first.spacingBetweenSlicesMm;
    else if (first.sliceThicknessMm && *first.sliceThicknessMm > 0)
        dz = *first.sliceThicknessMm;
    if (entries.size() > 1)
        geo.warnings.push_back(str(first.path, ": the frames have no positions; assuming ", dz,
                                   " mm between frames along the normal, in file order"));
    SliceAxis axis{scale(normal, dz), Vec3{0, 0, 0}};
    if (entries[0].info->positionMm) axis.origin = *entries[0].info->positionMm;
    for (const SliceEntry& e : entries) geo.slices.push_back(e.ref);
    return axis;
}

// Orders the slices along the normal; each needs a position.
void sortAlongNormal(const ScanData& sd, std::vector<SliceEntry>& entries, const Vec3& normal) {
    bool positions = true;
    for (const SliceEntry& e : entries) positions &= bool(e.info->positionMm);
    if (!positions)
        for (const SliceEntry& e : entries)
            if (!e.info->positionMm)
                fail(ErrorCategory::Input, label(sd, e.ref),
                     ": no ImagePositionPatient; the slices cannot be ordered");
    for (SliceEntry& e : entries) e.s = dot(*e.info->positionMm, normal);
    std::stable_sort(entries.begin(), entries.end(),
                     [&](const SliceEntry& a, const SliceEntry& b) { return a.s < b.s; });
}

/// The steps along the normal between successive (sorted) slices; none may be 0.
std::vector<double> normalSteps(const ScanData& sd, const std::vector<SliceEntry>& entries) {
    std::vector<double> ds;
    for (size_t k = 0; k + 1 < entries.size(); ++k) {
        const double d = entries[k + 1].s - entries[k].s;
        if (d < SPACING_ABSOLUTE_TOLERANCE_MM)
            fail(ErrorCategory::Input, label(sd, entries[k + 1].ref),
                 ": duplicate position: same slice position as ", label(sd, entries[k].ref), " ",
                 fmt(*entries[k].info->positionMm),
                 " (several acquisitions, echoes or phases in one series that no tag tells "
                 "apart?)");
        ds.push_back(d);
    }
    return ds;
}

/// The regular grid of slice positions: the tolerance of its spacing (the median step) and
/// the grid index k of each slice (gaps of missing slices included).
struct SliceGrid {
    double tolerance = 0.0;
    std::vector<int64_t> index;
};

/// Checks each step is the spacing or, a missing-slice gap, a whole multiple of it; counts
/// the missing slices in geo.filled (an error unless @p fillMissing).
SliceGrid sliceGrid(const ScanData& sd, const std::vector<SliceEntry>& entries,
                    const std::vector<double>& ds, bool fillMissing, Geometry& geo) {
    std::vector<double> sorted = ds;
    std::nth_element(sorted.begin(), sorted.begin() + sorted.size() / 2, sorted.end());
    const double h = sorted[sorted.size() / 2];
    const double tol = std::max(SPACING_RELATIVE_TOLERANCE * h, SPACING_ABSOLUTE_TOLERANCE_MM);
    std::vector<int64_t> index(entries.size(), 0);
    for (size_t k = 0; k < ds.size(); ++k) {
        const double m = std::round(ds[k] / h);
        const auto& a = entries[k];
        const auto& b = entries[k + 1];
        if (m >= 2 && std::abs(ds[k] - m * h) <= tol * m) {
            // A gap wider than the series is not missing slices (and would be filled with
            // gigabytes of background): a second volume far away, or a damaged position.
            if (m - 1 > double(entries.size()))
                fail(ErrorCategory::Input, label(sd, b.ref), ": a gap of ", ds[k], " mm from ",
                     label(sd, a.ref), " would need ", m - 1, " missing slices, more than the ",
                     entries.size(), " the series has");
            if (!fillMissing)
                fail(ErrorCategory::Input, label(sd, b.ref), ": missing slice", m > 2 ? "s" : "",
                     ": ", int64_t(m) - 1, " between ", label(sd, a.ref), " and this one (step ",
                     ds[k], " mm where the spacing is ", h, " mm; ",
                     optionName("fill-missing-slices"), " fills the gap)");
            geo.filled += int64_t(m) - 1;
        } else if (m != 1 || std::abs(ds[k] - h) > tol) {
            fail(ErrorCategory::Input, label(sd, b.ref), ": non-uniform spacing: ", ds[k],
                 " mm from ", label(sd, a.ref), " where the spacing is ", h, " mm (tolerance ", tol,
                 " mm)");
        }
        index[k + 1] = index[k] + int64_t(std::max(m, 1.0));
    }
    return {tol, std::move(index)};
}

/// The step vector from the end positions; every slice must lie on that line.
Vec3 stepAlongLine(const ScanData& sd, const std::vector<SliceEntry>& entries,
                   const SliceGrid& grid) {
    const Vec3 p0 = *entries.front().info->positionMm;
    const Vec3 pn = *entries.back().info->positionMm;
    const Vec3 step = scale(sub(pn, p0), 1.0 / double(grid.index.back()));
    const double tol = grid.tolerance;
    for (size_t k = 0; k < entries.size(); ++k) {
        const Vec3 expect = add(p0, scale(step, double(grid.index[k])));
        const double off = norm(sub(*entries[k].info->positionMm, expect));
        if (off > tol)
            fail(ErrorCategory::Input, label(sd, entries[k].ref),
                 ": non-uniform spacing: position ", fmt(*entries[k].info->positionMm), " is ", off,
                 " mm off the regular slice grid from ", label(sd, entries.front().ref), " to ",
                 label(sd, entries.back().ref), " (step ", fmt(step), ", tolerance ", tol, " mm)");
    }
    return step;
}

/// The slice axis from the slices' positions: sorts @p entries along the normal and puts
/// them in geo.slices, gaps (file -1) where slices are missing.
SliceAxis axisFromPositions(const ScanData& sd, std::vector<SliceEntry>& entries,
                            const Vec3& normal, bool fillMissing, Geometry& geo) {
    sortAlongNormal(sd, entries, normal);
    const std::vector<double> ds = normalSteps(sd, entries);
    const SliceGrid grid = sliceGrid(sd, entries, ds, fillMissing, geo);
    const Vec3 step = stepAlongLine(sd, entries, grid);
    for (size_t k = 0; k < entries.size(); ++k) {
        if (k > 0)
            for (int64_t gap = grid.index[k - 1] + 1; gap < grid.index[k]; ++gap)
                geo.slices.push_back(SliceRef{-1, 0});
        geo.slices.push_back(entries[k].ref);
    }
    return {step, *entries.front().info->positionMm};
}

/// Sets the spacing along k, the origin, the dims, the direction and the tilt of the slice
/// axis off the normal.
void placeVolume(const VolumeGroup& g, const SliceFrame& frame, const SliceAxis& axis,
                 Geometry& geo) {
    const double stepLength = norm(axis.step);
    const Vec3 k = scale(axis.step, 1.0 / stepLength);
    geo.spacingMm[2] = stepLength;
    geo.originMm = axis.origin;
    geo.dims = {g.columns, g.rows, int64_t(geo.slices.size())};
    // Columns of the row-major direction matrix: i (row vector), j (column vector), k (step).
    for (int r = 0; r < 3; ++r) {
        geo.direction[size_t(r * 3 + 0)] = frame.row[size_t(r)];
        geo.direction[size_t(r * 3 + 1)] = frame.col[size_t(r)];
        geo.direction[size_t(r * 3 + 2)] = k[size_t(r)];
    }
    const double cosTilt = std::clamp(dot(k, frame.normal), -1.0, 1.0);
    geo.tiltDeg = std::acos(cosTilt) * 180.0 / std::numbers::pi;
    if (geo.tiltDeg < 1e-4) geo.tiltDeg = 0.0;
}

/// The geometry of volume @p volume of @p g (DICOM PS3.3 C.7.6.2); throws Error(Input)
/// naming the files.
Geometry computeGeometry(const ScanData& sd, const VolumeGroup& g, size_t volume,
                         bool fillMissing) {
    Geometry geo;
    std::vector<SliceEntry> entries = sliceEntries(sd, g, volume);
    CHECK(!entries.empty());
    const DicomFileHeader& first = sd.headers[size_t(entries[0].ref.file)];
    setPixelSpacing(sd, entries, first, geo);
    const SliceFrame frame = sliceFrame(sd, entries, first, geo);
    const SliceAxis axis = (entries.size() == 1 || g.framesInFileOrder)
                               ? axisFromHeader(entries, first, frame.normal, geo)
                               : axisFromPositions(sd, entries, frame.normal, fillMissing, geo);
    placeVolume(g, frame, axis, geo);
    return geo;
}

}  // namespace

const char* dicomdetail::volumeTagName(VolumeTag tag) {
    switch (tag) {
        case VolumeTag::TemporalPosition:
            return "temporal position";
        case VolumeTag::AcquisitionNumber:
            return "acquisition number";
        case VolumeTag::Echo:
            return "echo";
        case VolumeTag::BValue:
            return "b-value";
        case VolumeTag::GradientDirection:
            return "gradient direction";
        case VolumeTag::PhilipsPhase:
            return "Philips phase number";
        case VolumeTag::PhilipsLabel:
            return "Philips label type";
        case VolumeTag::StackId:
            return "stack ID";
        case VolumeTag::Count:
            break;
    }
    return "?";
}

namespace {

/// The tags that may tell the images of @p images apart, in the order VolumeSplit.h tries
/// them: the VolumeTag tags, each DimensionIndexValues entry, then the file of a multi-frame
/// image (a multi-frame file that nothing else distinguishes is a volume of its own).
std::vector<VolumeCandidate> volumeCandidates(const ScanData& sd,
                                              const std::vector<SliceRef>& images) {
    std::vector<VolumeCandidate> out;
    auto frame = [&](const SliceRef& s) -> const FrameInfo& {
        return sd.headers[size_t(s.file)].frameInfo[size_t(s.frame)];
    };
    for (size_t t = 0; t < size_t(VolumeTag::Count); ++t) {
        VolumeCandidate c{volumeTagName(VolumeTag(t)), {}};
        for (const SliceRef& s : images) c.values.push_back(frame(s).volumeTags[t]);
        out.push_back(std::move(c));
    }
    size_t dimensions = 0;
    for (const SliceRef& s : images)
        dimensions = std::max(dimensions, frame(s).dimensionIndex.size());
    for (size_t d = 0; d < dimensions; ++d) {
        const auto& pointers = sd.headers[size_t(images[0].file)].dimensionPointers;
        VolumeCandidate c{str("dimension index ", d + 1), {}};
        if (d < pointers.size() && !pointers[d].empty()) c.name += " " + pointers[d];
        for (const SliceRef& s : images) {
            const auto& index = frame(s).dimensionIndex;
            c.values.push_back(d < index.size() ? index[d] : "");
        }
        out.push_back(std::move(c));
    }
    VolumeCandidate file{"file", {}};
    for (const SliceRef& s : images) {
        const DicomFileHeader& h = sd.headers[size_t(s.file)];
        file.values.push_back(h.frames > 1 ? h.path : "");
    }
    out.push_back(std::move(file));
    return out;
}

/// The volumes of @p g (VolumeSplit.h): one unless images share slice positions and tags tell
/// them apart.
void splitGroup(const ScanData& sd, VolumeGroup& g) {
    std::vector<SliceRef> images;
    for (size_t hi : g.headers)
        for (int64_t f = 0; f < sd.headers[hi].frames; ++f) images.push_back({int64_t(hi), f});
    const bool positions = std::all_of(images.begin(), images.end(), [&](const SliceRef& s) {
        return bool(sd.headers[size_t(s.file)].frameInfo[size_t(s.frame)].positionMm);
    });
    if (g.framesInFileOrder || !positions || images.size() < 2) {
        g.volumes = {images};
        g.volumeLabels = {""};
        return;
    }
    const auto o = g.orientation.value_or(std::array<double, 6>{1, 0, 0, 0, 1, 0});
    Vec3 normal = cross({o[0], o[1], o[2]}, {o[3], o[4], o[5]});
    const double length = norm(normal);
    if (!(length > 1e-6 && std::isfinite(length))) {  // the geometry reports the orientation
        g.volumes = {images};
        g.volumeLabels = {""};
        return;
    }
    normal = scale(normal, 1.0 / length);
    std::vector<double> along;
    for (const SliceRef& s : images)
        along.push_back(
            dot(*sd.headers[size_t(s.file)].frameInfo[size_t(s.frame)].positionMm, normal));
    const VolumeSplit split =
        splitVolumes(along, volumeCandidates(sd, images), SPACING_ABSOLUTE_TOLERANCE_MM);
    g.volumes.clear();
    for (const auto& volume : split.volumes) {
        g.volumes.emplace_back();
        for (size_t i : volume) g.volumes.back().push_back(images[i]);
    }
    g.volumeLabels = split.labels;
    g.splitBy = split.by;
}

/// What the scan reports of @p g: the dims of its first volume, the files of all, and the
/// first geometry problem of any volume.
DicomSeriesSummary summarize(const ScanData& sd, const VolumeGroup& g) {
    const DicomFileHeader& h0 = sd.headers[g.headers[0]];
    DicomSeriesSummary v;
    v.seriesUid = g.seriesUid;
    v.seriesNumber = h0.seriesNumber;
    v.description = h0.seriesDescription;
    v.modality = h0.modality;
    v.orientation = g.orientation ? joinValues(g.orientation->data(), 6) : "";
    if (auto it = sd.badBySeries.find(g.seriesUid); it != sd.badBySeries.end())
        v.badFiles = it->second;
    for (size_t hi : g.headers) v.slices += sd.headers[hi].frames;
    v.volumeLabels = g.volumeLabels;
    v.splitBy = g.splitBy;
    std::set<std::string> listed;
    auto list = [&](const std::vector<SliceRef>& slices) {
        for (const SliceRef& s : slices)
            if (s.file >= 0 && listed.insert(sd.headers[size_t(s.file)].path).second)
                v.files.push_back(sd.headers[size_t(s.file)].path);
    };
    for (size_t t = 0; t < g.volumes.size(); ++t) {
        try {
            const Geometry geo = computeGeometry(sd, g, t, false);
            if (t == 0) v.dims = geo.dims;
            list(geo.slices);
        } catch (const Error& e) {
            if (v.problem.empty())
                v.problem =
                    g.volumes.size() > 1 ? str("volume ", t, ": ", e.message()) : e.message();
            if (t == 0) v.dims = {g.columns, g.rows, int64_t(g.volumes[0].size())};
            list(g.volumes[t]);
        }
    }
    return v;
}

ScanData scanInternal(const std::vector<std::string>& paths) {
    ScanData sd;
    std::vector<std::string> files;
    collectFiles(paths, files);
    sd.headers.resize(files.size());
    installGdcmTrace();
    tbb::parallel_for(size_t(0), files.size(),
                      [&](size_t i) { sd.headers[i] = readDicomHeader(files[i]); });

    DicomScanResult& r = sd.result;
    r.files = int64_t(files.size());
    for (size_t i = 0; i < sd.headers.size(); ++i) {
        const DicomFileHeader& h = sd.headers[i];
        switch (h.kind) {
            case FileKind::NotDicom:
                ++r.nonDicomFiles;
                break;
            case FileKind::NonImage:
                ++r.nonImageObjects;
                break;
            case FileKind::Unsupported:
                r.skipped.push_back(str(h.path, ": ", h.reason));
                break;
            case FileKind::Bad:
                if (!h.seriesUid.empty())
                    sd.badBySeries[h.seriesUid].push_back(str(h.path, ": ", h.reason));
                else
                    sd.unknownSeriesBad.push_back(str(h.path, ": ", h.reason));
                break;
            case FileKind::Image: {
                const auto& iop = h.frameInfo[0].orientation;
                const bool inFileOrder = h.frames > 1 && !h.framePositionsKnown;
                VolumeGroup* target = nullptr;
                if (!inFileOrder)
                    for (VolumeGroup& g : sd.groups)
                        if (!g.framesInFileOrder && g.seriesUid == h.seriesUid &&
                            g.rows == h.rows && g.columns == h.columns &&
                            sameOrientation(g.orientation, iop)) {
                            target = &g;
                            break;
                        }
                if (!target) {
                    sd.groups.push_back(VolumeGroup{
                        h.seriesUid, iop, h.rows, h.columns, inFileOrder, {}, {}, {}, {}});
                    target = &sd.groups.back();
                }
                target->headers.push_back(i);
                break;
            }
        }
    }
    // Bad files of a series none of whose images survived stay visible as broken.
    r.broken = sd.unknownSeriesBad;
    for (const auto& entry : sd.badBySeries) {
        const std::string& uid = entry.first;  // (clang 14 cannot capture structured bindings)
        if (std::none_of(sd.groups.begin(), sd.groups.end(),
                         [&](const VolumeGroup& g) { return g.seriesUid == uid; }))
            r.broken.insert(r.broken.end(), entry.second.begin(), entry.second.end());
    }

    auto seriesNumber = [&](const VolumeGroup& g) {
        const std::string& s = sd.headers[g.headers[0]].seriesNumber;
        char* end = nullptr;
        const double v = std::strtod(s.c_str(), &end);
        return s.empty() || *end ? std::numeric_limits<double>::infinity() : v;
    };
    std::stable_sort(sd.groups.begin(), sd.groups.end(),
                     [&](const VolumeGroup& a, const VolumeGroup& b) {
                         const double na = seriesNumber(a), nb = seriesNumber(b);
                         if (na != nb) return na < nb;
                         if (a.seriesUid != b.seriesUid) return a.seriesUid < b.seriesUid;
                         return sd.headers[a.headers[0]].path < sd.headers[b.headers[0]].path;
                     });

    for (VolumeGroup& g : sd.groups) {
        splitGroup(sd, g);
        r.volumes.push_back(summarize(sd, g));
    }
    return sd;
}

std::string hex64(uint64_t v) {
    char buf[17];
    std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(v));
    return buf;
}

/// FNV-1a 64 over the sorted "name\0size\n" lines of @p files.
std::string fileListDigest(const std::vector<const DicomFileHeader*>& files) {
    std::vector<std::string> lines;
    for (const auto* h : files)
        lines.push_back(fs::path(h->path).filename().string() + '\0' + std::to_string(h->fileSize) +
                        '\n');
    std::sort(lines.begin(), lines.end());
    uint64_t hash = 0xcbf29ce484222325ull;
    for (const auto& line : lines)
        for (unsigned char c : line) {
            hash ^= c;
            hash *= 0x100000001b3ull;
        }
    return hex64(hash);
}

DType storedDType(const DicomFileHeader& h) {
    const bool s = h.pixelRepresentation == 1;
    switch (h.bitsAllocated) {
        case 8:
            return s ? DType::Int8 : DType::UInt8;
        case 16:
            return s ? DType::Int16 : DType::UInt16;
        default:
            return s ? DType::Int32 : DType::UInt32;
    }
}

// --- the streaming source ------------------------------------------------------------------------

class DicomVolumeSource final : public VolumeSource {
public:
    DicomVolumeSource(VolumeInfo info, std::vector<DicomFileHeader> headers,
                      std::vector<SliceRef> slices, OutputMapping mapping, float fillValue,
                      bool skipBadSlices, int lookAhead)
        : mInfo(std::move(info)),
          mHeaders(std::move(headers)),
          mSlices(std::move(slices)),
          mMapping(mapping),
          mFill(fillValue),
          mSkipBad(skipBadSlices),
          mPlaneSize(size_t(mInfo.dims[0] * mInfo.dims[1])) {
        int w = lookAhead;
        if (w <= 0) w = std::clamp(2 * tbb::this_task_arena::max_concurrency(), 4, 32);
        const size_t byMemory = std::max<size_t>(1, LOOK_AHEAD_BYTES_MAX / (mPlaneSize * 4));
        mWindow = int64_t(std::min<size_t>(size_t(w), byMemory));
        mSaturationWarned.assign(mHeaders.size(), false);
        mDecodeWarned.assign(mHeaders.size(), false);
    }

    const VolumeInfo& info() const override { return mInfo; }
    int64_t nextPlane() const override { return mNext; }
    void rewind() override {
        mNext = 0;
        mEnd = mInfo.dims[2];
    }
    void selectPlanes(int64_t first, int64_t end) override {
        checkSelection(first, end);
        mNext = first;  // one file (or frame) per plane: nothing before it is read
        mEnd = end;
        mCacheFirst = -1;
        mCacheCount = 0;
    }

    void readPlanes(int64_t count, float* out) override {
        if (count < 0 || mNext + count > mInfo.dims[2])
            fail(ErrorCategory::Internal, mInfo.source, ": reading planes ", mNext, "..",
                 mNext + count - 1, " of ", mInfo.dims[2]);
        for (int64_t i = 0; i < count; ++i, ++mNext) {
            if (mNext < mCacheFirst || mNext >= mCacheFirst + int64_t(mCacheCount)) fill(mNext);
            const auto& plane = mCache[size_t(mNext - mCacheFirst)];
            std::memcpy(out + size_t(i) * mPlaneSize, plane.data(), mPlaneSize * sizeof(float));
        }
    }

private:
    /// Decodes planes [first, first + window) in parallel, one task per file.
    void fill(int64_t first) {
        const int64_t n = std::min(mWindow, std::max(mEnd, first + 1) - first);
        mCache.resize(size_t(n));
        for (auto& p : mCache) p.resize(mPlaneSize);
        struct Task {
            int64_t file;
            std::vector<int64_t> frames;
            std::vector<float*> out;
            int64_t clamped = 0;
            std::string error;
        };
        std::vector<Task> tasks;
        std::map<int64_t, size_t> byFile;
        for (int64_t i = 0; i < n; ++i) {
            const SliceRef& s = mSlices[size_t(first + i)];
            if (s.file < 0) {
                std::fill(mCache[size_t(i)].begin(), mCache[size_t(i)].end(), mFill);
                continue;
            }
            auto [it, added] = byFile.try_emplace(s.file, tasks.size());
            if (added) tasks.push_back(Task{s.file, {}, {}, 0, {}});
            tasks[it->second].frames.push_back(s.frame);
            tasks[it->second].out.push_back(mCache[size_t(i)].data());
        }
        tbb::parallel_for(size_t(0), tasks.size(), [&](size_t t) {
            Task& task = tasks[t];
            try {
                task.clamped =
                    decodeFrames(mHeaders[size_t(task.file)], task.frames, task.out, mMapping);
            } catch (const Error& e) {
                task.error = e.message();
            } catch (const std::exception& e) {
                task.error = str(mHeaders[size_t(task.file)].path, ": ", e.what());
            }
        });
        for (Task& task : tasks) {
            const DicomFileHeader& h = mHeaders[size_t(task.file)];
            if (!task.error.empty()) {
                if (!mSkipBad)
                    fail(ErrorCategory::Input, task.error, " (", optionName("skip-bad-slices"),
                         " converts without it)");
                if (!mDecodeWarned[size_t(task.file)])
                    logWarning(str(task.error, "; skipped: its plane(s) are filled with ", mFill));
                mDecodeWarned[size_t(task.file)] = true;
                for (float* p : task.out) std::fill(p, p + mPlaneSize, mFill);
            }
            if (task.clamped > 0 && !mSaturationWarned[size_t(task.file)]) {
                mSaturationWarned[size_t(task.file)] = true;
                logWarning(str(h.path, ": ", task.clamped, " voxels saturated to the ",
                               toString(mInfo.dtype), " range [", mMapping.clampMin, ", ",
                               mMapping.clampMax, "] after rescale"));
            }
        }
        mCacheFirst = first;
        mCacheCount = size_t(n);
    }

    VolumeInfo mInfo;
    std::vector<DicomFileHeader> mHeaders;
    std::vector<SliceRef> mSlices;
    OutputMapping mMapping;
    float mFill;
    bool mSkipBad;
    size_t mPlaneSize;
    int64_t mWindow = 4;
    int64_t mNext = 0;
    int64_t mEnd = mInfo.dims[2];  ///< no plane from here on is decoded ahead
    std::vector<std::vector<float>> mCache;
    int64_t mCacheFirst = -1;
    size_t mCacheCount = 0;
    std::vector<bool> mSaturationWarned;  // per file: warn once
    std::vector<bool> mDecodeWarned;
};

std::string joined(const std::vector<std::string>& parts, const char* separator) {
    std::string out;
    for (const auto& p : parts) out += (out.empty() ? "" : separator) + p;
    return out;
}

std::string joinPaths(const std::vector<std::string>& paths) {
    return joined(paths, ", ");
}

/// The "nothing to open" error: the reason of a single file, or a summary.
[[noreturn]] void failNoImages(const std::vector<std::string>& paths, const ScanData& sd) {
    const DicomScanResult& r = sd.result;
    std::vector<std::string> reasons = r.broken;
    reasons.insert(reasons.end(), r.skipped.begin(), r.skipped.end());
    std::error_code ec;
    if (paths.size() == 1 && r.files == 1 && !fs::is_directory(paths[0], ec)) {
        // One file given: its own problem is the message.
        const DicomFileHeader& h = sd.headers[0];
        if (!reasons.empty()) fail(ErrorCategory::Input, reasons[0]);
        if (h.kind == FileKind::NonImage)
            fail(ErrorCategory::Input, h.path, ": ", h.reason, "; no image to convert");
        fail(ErrorCategory::Input, h.path, ": not a DICOM file");
    }
    std::string msg = str(joinPaths(paths), ": no DICOM images found (", r.files,
                          r.files == 1 ? " file: " : " files: ", r.nonDicomFiles, " not DICOM, ",
                          r.nonImageObjects, " DICOM objects without pixel data, ",
                          r.skipped.size(), " unsupported, ", r.broken.size(), " broken)");
    for (size_t i = 0; i < reasons.size() && i < 10; ++i) msg += "\n  " + reasons[i];
    if (reasons.size() > 10) msg += str("\n  ... and ", reasons.size() - 10, " more");
    fail(ErrorCategory::Input, msg);
}

}  // namespace

// --- public API ------------------------------------------------------------------------------

DicomScanResult scanDicom(const std::vector<std::string>& paths) {
    return scanInternal(paths).result;
}

bool startsWithDataSetElements(const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    uint8_t b[64];
    in.read(reinterpret_cast<char*>(b), sizeof b);
    const size_t n = size_t(in.gcount());
    if (n < 12) return false;
    static const char* const VRS[] = {"AE", "AS", "AT", "CS", "DA", "DS", "DT", "FD",
                                      "FL", "IS", "LO", "LT", "OB", "OD", "OF", "OL",
                                      "OW", "PN", "SH", "SL", "SQ", "SS", "ST", "TM",
                                      "UC", "UI", "UL", "UN", "UR", "US", "UT"};
    for (const bool big : {false, true}) {
        auto u16 = [&](size_t i) {
            return big ? unsigned(b[i]) << 8 | b[i + 1] : unsigned(b[i + 1]) << 8 | b[i];
        };
        const unsigned group = u16(0), element = u16(2);
        if (group != 0x0002 && group != 0x0008) continue;
        for (const char* vr : VRS)  // explicit VR
            if (b[4] == uint8_t(vr[0]) && b[5] == uint8_t(vr[1])) return true;
        // Implicit VR: a short first value, then the next element of the group.
        const size_t length = big ? size_t(u16(4)) << 16 | u16(6) : size_t(u16(6)) << 16 | u16(4);
        if (length + 12 <= n && u16(8 + length) == group && u16(10 + length) > element) return true;
    }
    return false;
}

bool looksLikeDicom(const std::string& path) {
    std::error_code ec;
    if (fs::is_directory(path, ec)) return true;
    std::string ext = fs::path(path).extension().string();
    for (char& c : ext) c = char(std::tolower(static_cast<unsigned char>(c)));
    if (ext == ".dcm" || ext == ".dicom" || ext == ".ima") return true;
    std::ifstream in(path, std::ios::binary);
    char buf[132];
    return in.read(buf, sizeof buf) && std::memcmp(buf + 128, "DICM", 4) == 0;
}

namespace {

std::string dimsText(const std::array<int64_t, 3>& d) {
    return str(d[0], "x", d[1], "x", d[2]);
}

/// "4D: 16 volumes of 64x64x8 by temporal position (0: temporal position 1, ...)".
std::string fourDLine(const DicomSeriesSummary& v) {
    const size_t n = v.volumeCount();
    // The first four and the last when there are more than six.
    std::vector<std::string> shown;
    for (size_t t = 0; t < n; ++t)
        if (n <= 6 || t < 4 || t == n - 1) shown.push_back(str(t, ": ", v.volumeLabels[t]));
    if (n > 6) shown.insert(shown.end() - 1, "...");
    const std::string which = joined(shown, "; ");
    return str("4D: ", n, " volumes of ", dimsText(v.dims), " by ", joined(v.splitBy, " and "),
               " (", which, ")");
}

}  // namespace

std::string describeDicomScan(const DicomScanResult& scan) {
    std::ostringstream os;
    if (!scan.volumes.empty()) {
        size_t uidWidth = 10;
        for (const auto& v : scan.volumes) uidWidth = std::max(uidWidth, v.seriesUid.size());
        os << std::left << std::setw(4) << "#" << std::setw(int(uidWidth) + 2) << "series UID"
           << std::setw(8) << "number" << std::setw(10) << "modality" << std::setw(16) << "dims"
           << std::setw(8) << "slices"
           << "description\n";
        for (size_t i = 0; i < scan.volumes.size(); ++i) {
            const auto& v = scan.volumes[i];
            os << std::left << std::setw(4) << i << std::setw(int(uidWidth) + 2) << v.seriesUid
               << std::setw(8) << (v.seriesNumber.empty() ? "-" : v.seriesNumber) << std::setw(10)
               << (v.modality.empty() ? "-" : v.modality) << std::setw(16) << dimsText(v.dims)
               << std::setw(8) << v.slices << v.description << "\n";
            if (v.volumeCount() > 1) os << "    " << fourDLine(v) << "\n";
            if (!v.problem.empty()) os << "    problem: " << v.problem << "\n";
            for (const auto& b : v.badFiles) os << "    bad slice: " << b << "\n";
        }
    }
    size_t volumes = 0, fourD = 0;
    for (const auto& v : scan.volumes) {
        volumes += v.volumeCount();
        fourD += v.volumeCount() > 1;
    }
    os << scan.files << (scan.files == 1 ? " file: " : " files: ") << volumes << " volume"
       << (volumes == 1 ? "" : "s") << (fourD ? str(" (", fourD, " 4D series)") : "") << ", "
       << scan.nonDicomFiles << " not DICOM, " << scan.nonImageObjects
       << " without pixel data (SR, RTSTRUCT, ...), " << scan.skipped.size() << " unsupported, "
       << scan.broken.size() << " broken\n";
    for (const auto& s : scan.skipped) os << "  unsupported: " << s << "\n";
    for (const auto& s : scan.broken) os << "  broken: " << s << "\n";
    return os.str();
}

namespace {

// --- opening one volume --------------------------------------------------------------------------

/// The volumes --series names: the one at that index, else those of that series UID.
std::vector<size_t> matchingVolumes(const DicomScanResult& r, const std::string& want) {
    const bool isIndex = std::all_of(want.begin(), want.end(), [](char c) {
        return std::isdigit(static_cast<unsigned char>(c));
    });
    std::vector<size_t> matches;
    if (isIndex) {
        const size_t i = size_t(std::strtoull(want.c_str(), nullptr, 10));
        if (i < r.volumes.size()) matches.push_back(i);
    }
    for (size_t i = 0; matches.empty() && i < r.volumes.size(); ++i)
        if (r.volumes[i].seriesUid == want) matches.push_back(i);
    if (!isIndex)
        for (size_t i = matches.empty() ? r.volumes.size() : matches[0] + 1; i < r.volumes.size();
             ++i)
            if (r.volumes[i].seriesUid == want) matches.push_back(i);
    return matches;
}

/// The index of the volume to open: the only one, or the one --series names.
size_t chooseVolume(const std::vector<std::string>& paths, const DicomScanResult& r,
                    const std::string& series) {
    if (series.empty()) {
        if (r.volumes.size() > 1) {
            const bool oneSeries =
                std::all_of(r.volumes.begin(), r.volumes.end(),
                            [&](const auto& v) { return v.seriesUid == r.volumes[0].seriesUid; });
            fail(ErrorCategory::Input, joinPaths(paths), ": ", r.volumes.size(), " volumes found",
                 oneSeries ? " in one series (mixed orientations or matrix sizes)" : "",
                 "; choose one with ", optionName("series"), " (UID or #):\n",
                 describeDicomScan(r));
        }
        return 0;
    }
    const std::vector<size_t> matches = matchingVolumes(r, series);
    if (matches.empty())
        fail(ErrorCategory::Input, joinPaths(paths), ": no volume '", series, "'; found:\n",
             describeDicomScan(r));
    if (matches.size() > 1)
        fail(ErrorCategory::Input, joinPaths(paths), ": series ", series, " holds ", matches.size(),
             " volumes (mixed orientations or matrix sizes); choose one by #:\n",
             describeDicomScan(r));
    return matches[0];
}

/// The volume of a 4D series to open: the one --volume names; none is needed for a 3D one.
size_t chooseTimePoint(const std::vector<std::string>& paths, const DicomSeriesSummary& v,
                       std::optional<int64_t> volume) {
    const int64_t n = int64_t(v.volumeCount());
    if (!volume && n > 1)
        fail(ErrorCategory::Usage, joinPaths(paths), ": series ",
             v.seriesNumber.empty() ? v.seriesUid : v.seriesNumber, " is ", fourDLine(v),
             ": pick one with ", optionName("volume"), " T (0..", n - 1, ")");
    const int64_t t = volume.value_or(0);
    if (t < 0 || t >= n)
        fail(ErrorCategory::Usage, joinPaths(paths), ": ", optionName("volume"), " ", t,
             " is not one of its ", n, n == 1 ? " volume" : " volumes", " (0..", n - 1, ")");
    return size_t(t);
}

std::string countOf(size_t n, const char* one, const char* many) {
    return str(n, " ", n == 1 ? one : many);
}

/// Logs what the scan left out, so that a folder read whole says so (broken files whose
/// series is unknown are reported as bad slices).
void logIgnored(const std::vector<std::string>& paths, const DicomScanResult& r) {
    std::vector<std::string> ignored;
    if (r.nonDicomFiles > 0)
        ignored.push_back(countOf(size_t(r.nonDicomFiles), "file not DICOM", "files not DICOM"));
    if (r.nonImageObjects > 0)
        ignored.push_back(countOf(size_t(r.nonImageObjects), "DICOM object", "DICOM objects") +
                          " without pixel data (SR, RTSTRUCT, ...)");
    if (!r.skipped.empty())
        ignored.push_back(countOf(r.skipped.size(), "unsupported image", "unsupported images") +
                          " (" + r.skipped[0] + (r.skipped.size() > 1 ? "; ..." : "") + ")");
    if (r.volumes.size() > 1)
        ignored.push_back(countOf(r.volumes.size() - 1, "other volume", "other volumes") +
                          " ('volcast info' lists them)");
    if (!ignored.empty()) {
        std::string msg = str(joinPaths(paths), ": ", r.files, " files scanned; ignored ");
        for (size_t i = 0; i < ignored.size(); ++i) msg += (i ? ", " : "") + ignored[i];
        logInfo(msg);
    }
}

/// Bad slices: the series' own, and broken files whose series is unknown. An error unless
/// @p skipBadSlices, else a warning for each.
void checkBadSlices(const ScanData& sd, const DicomSeriesSummary& summary, bool skipBadSlices) {
    std::vector<std::string> bad = summary.badFiles;
    bad.insert(bad.end(), sd.unknownSeriesBad.begin(), sd.unknownSeriesBad.end());
    if (bad.empty()) return;
    if (!skipBadSlices)
        fail(ErrorCategory::Input, bad[0],
             bad.size() > 1 ? str(" (and ", bad.size() - 1, " more bad files)") : "", "; ",
             optionName("skip-bad-slices"), " converts without ", bad.size() > 1 ? "them" : "it");
    for (const auto& b : bad) logWarning(str(b, "; skipped"));
}

/// What the values of a volume's slices need: the image whose tags describe the volume, the
/// files read, the range of rescaled values, and the padding and fill values.
struct SliceValues {
    std::vector<const DicomFileHeader*> used;  // each file once, in slice order
    const DicomFileHeader* firstImage = nullptr;
    const FrameInfo* firstFrame = nullptr;
    bool integral = true;       // every slope 1 and every intercept an integer
    bool uniformStored = true;  // one BitsAllocated and PixelRepresentation
    bool anyPadding = false;
    double lo = std::numeric_limits<double>::infinity();
    double hi = -std::numeric_limits<double>::infinity();
    double padOut = 0.0;     // the padding value, rescaled
    double fillValue = 0.0;  // the value of filled (missing) slices
};

/// The values of the volume's slices, gathered for the one output mapping of the volume.
SliceValues sliceValues(const ScanData& sd, const Geometry& geo) {
    SliceValues v;
    for (const SliceRef& s : geo.slices) {
        if (s.file < 0) continue;
        const DicomFileHeader& h = sd.headers[size_t(s.file)];
        const FrameInfo& fi = h.frameInfo[size_t(s.frame)];
        if (!v.firstImage) {
            v.firstImage = &h;
            v.firstFrame = &fi;
        }
        if (v.used.empty() || v.used.back() != &h) v.used.push_back(&h);
        v.integral &= fi.slope == 1.0 && fi.intercept == std::round(fi.intercept);
        v.uniformStored &= h.bitsAllocated == v.firstImage->bitsAllocated &&
                           h.pixelRepresentation == v.firstImage->pixelRepresentation;
        const double a = fi.slope * double(h.storedMin()) + fi.intercept;
        const double b = fi.slope * double(h.storedMax()) + fi.intercept;
        v.lo = std::min({v.lo, a, b});
        v.hi = std::max({v.hi, a, b});
        if (h.paddingValue && !v.anyPadding) {
            v.anyPadding = true;
            const int64_t p =
                h.monochrome1 ? h.storedMin() + h.storedMax() - *h.paddingValue : *h.paddingValue;
            v.padOut = fi.slope * double(p) + fi.intercept;
        }
    }
    CHECK(v.firstImage != nullptr);
    const DicomFileHeader& first = *v.firstImage;
    const double zeroOut =
        v.firstFrame->slope *
            double(first.monochrome1 ? first.storedMin() + first.storedMax() : 0) +
        v.firstFrame->intercept;
    v.fillValue = v.anyPadding ? v.padOut : zeroOut;
    v.lo = std::min(v.lo, v.fillValue);
    v.hi = std::max(v.hi, v.fillValue);
    return v;
}

bool fitsRange(DType t, const SliceValues& v) {
    const auto [a, b] = dtypeLimits(t);
    return v.lo >= a && v.hi <= b;
}

/// The output type (see DicomReader.h): the stored type where the rescaled values fit it.
DType outputDType(const SliceValues& v) {
    if (!v.integral) return DType::Float32;
    if (v.uniformStored && fitsRange(storedDType(*v.firstImage), v))
        return storedDType(*v.firstImage);
    if (fitsRange(DType::Int16, v)) return DType::Int16;
    // Saturates the extremes (see DicomReader.h).
    if (v.firstImage->bitsAllocated <= 16) return DType::Int16;
    if (fitsRange(DType::Int32, v)) return DType::Int32;
    return DType::Float32;
}

/// The mapping to @p dtype; integer types clamp, and so do the padding and fill values.
OutputMapping outputMapping(DType dtype, SliceValues& v) {
    OutputMapping mapping;
    if (dtype != DType::Float32) {
        const auto [a, b] = dtypeLimits(dtype);
        mapping.clamp = true;
        mapping.clampMin = a;
        mapping.clampMax = b;
        v.padOut = std::clamp(v.padOut, a, b);
        v.fillValue = std::clamp(v.fillValue, a, b);
    }
    mapping.paddingValue = v.padOut;
    return mapping;
}

void putIfSet(std::map<std::string, std::string>& m, const char* key, const std::string& value) {
    if (!value.empty()) m[key] = value;
}

/// The volume's metadata (see DicomReader.h); logs a tilted slice axis.
void putMetadata(const VolumeGroup& group, const Geometry& geo, const SliceValues& v,
                 VolumeInfo& info) {
    auto& m = info.metadata;
    const DicomFileHeader& first = *v.firstImage;
    putIfSet(m, "modality", first.modality);
    putIfSet(m, "manufacturer", first.manufacturer);
    putIfSet(m, "manufacturerModel", first.manufacturerModel);
    putIfSet(m, "seriesUid", group.seriesUid);
    putIfSet(m, "seriesNumber", first.seriesNumber);
    putIfSet(m, "seriesDescription", first.seriesDescription);
    putIfSet(m, "windowCenter", v.firstFrame->windowCenter);
    putIfSet(m, "windowWidth", v.firstFrame->windowWidth);
    putIfSet(m, "units", first.units);
    putIfSet(m, "orientation", joinValues(geo.orientation.data(), 6));
    putIfSet(m, "frame", "LPS");
    putIfSet(m, "transferSyntax", first.transferSyntaxUid);
    putIfSet(m, "fileCount", std::to_string(v.used.size()));
    putIfSet(m, "fileListDigest", fileListDigest(v.used));
    if (geo.tiltDeg > 0) {
        std::ostringstream os;
        os << std::setprecision(6) << geo.tiltDeg;
        putIfSet(m, "sliceAxisTiltDeg", os.str());
        logInfo(str(info.source, ": the slice axis is ", os.str(),
                    " degrees off the slice normal (gantry tilt or sheared stack); kept exactly "
                    "in the direction matrix, not resampled"));
    }
}

VolumeInfo volumeInfo(const std::vector<std::string>& paths, const VolumeGroup& group,
                      const Geometry& geo, const SliceValues& v, DType dtype) {
    VolumeInfo info;
    info.dtype = dtype;
    info.dims = geo.dims;
    info.spacingMm = geo.spacingMm;
    info.originMm = geo.originMm;
    info.direction = geo.direction;
    info.source = joinPaths(paths);
    info.name = sourceName(paths);
    info.format = "dicom";
    info.modality = v.firstImage->modality;
    info.units = v.firstImage->units;
    if (v.anyPadding) info.backgroundHint = v.padOut;
    putMetadata(group, geo, v, info);
    logVerbose(str(info.source, ": DICOM series ", group.seriesUid, ", ", geo.dims[0], " x ",
                   geo.dims[1], " x ", geo.dims[2], ", ", toString(info.dtype)));
    return info;
}

/// The streaming source; it keeps only the headers of its own files.
std::unique_ptr<VolumeSource> makeSource(const ScanData& sd, const Geometry& geo, VolumeInfo info,
                                         const OutputMapping& mapping, double fillValue,
                                         const DicomOptions& options) {
    std::vector<DicomFileHeader> headers;
    std::map<int64_t, int64_t> remap;
    std::vector<SliceRef> slices = geo.slices;
    for (SliceRef& s : slices) {
        if (s.file < 0) continue;
        auto [it, added] = remap.try_emplace(s.file, int64_t(headers.size()));
        if (added) headers.push_back(sd.headers[size_t(s.file)]);
        s.file = it->second;
    }
    return std::make_unique<DicomVolumeSource>(std::move(info), std::move(headers),
                                               std::move(slices), mapping, float(fillValue),
                                               options.skipBadSlices, options.lookAheadPlanes);
}

}  // namespace

std::unique_ptr<VolumeSource> openDicom(const std::vector<std::string>& paths,
                                        const DicomOptions& options) {
    if (paths.empty()) fail(ErrorCategory::Usage, "DICOM input: no paths given");
    ScanData sd = scanInternal(paths);
    const DicomScanResult& r = sd.result;
    if (r.volumes.empty()) failNoImages(paths, sd);

    const size_t chosen = chooseVolume(paths, r, options.series);
    const DicomSeriesSummary& summary = r.volumes[chosen];
    const VolumeGroup& group = sd.groups[chosen];
    logIgnored(paths, r);
    checkBadSlices(sd, summary, options.skipBadSlices);
    const size_t volume = chooseTimePoint(paths, summary, options.volume);

    const Geometry geo = computeGeometry(sd, group, volume, options.fillMissingSlices);
    for (const auto& w : geo.warnings) logWarning(w);
    if (geo.filled > 0)
        logWarning(str(label(sd, *std::find_if(geo.slices.begin(), geo.slices.end(),
                                               [](const SliceRef& s) { return s.file >= 0; })),
                       ": ", geo.filled, " missing slice(s) filled with the fill value"));

    SliceValues values = sliceValues(sd, geo);
    const DType dtype = outputDType(values);
    const OutputMapping mapping = outputMapping(dtype, values);
    VolumeInfo info = volumeInfo(paths, group, geo, values, dtype);
    if (group.volumes.size() > 1)
        info.metadata["volume"] =
            str(volume, " of ", group.volumes.size(), " (4D: ", group.volumeLabels[volume], ")");
    return makeSource(sd, geo, std::move(info), mapping, values.fillValue, options);
}

}  // namespace volcast
