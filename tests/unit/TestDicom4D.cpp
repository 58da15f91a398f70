// Multi-volume (4D) DICOM series: synthetic series written with GDCM (volumes told apart by
// temporal position, diffusion b-value and direction, echo, enhanced frame content, or the
// multi-frame file), the splitting rule itself, and the six real multi-volume series of
// shared/data/dicom_4d_dcmqa against dcm2niix's NIfTI of them.

#include "converters/OpenInput.h"
#include "converters/dicom/DicomReader.h"
#include "converters/dicom/VolumeSplit.h"

#include "DicomFixture.h"
#include "TestSupport.h"
#include "core/Error.h"
#include "store/StoreReader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>

namespace volcast {
namespace {

namespace fs = std::filesystem;
using namespace dicomfixture;
using test::errorOf;
using test::q;
using test::TempDir;
using testing::ElementsAre;
using testing::HasSubstr;

constexpr int SLICES = 4;

/// The stored value of voxel (i, j, k) of the volume written t-th.
uint16_t voxel(int64_t i, int64_t j, int64_t k, int t) {
    return uint16_t(stored(i, j, k) + 1000 * t);
}

std::vector<uint16_t> planeOf(const Series& s, int64_t k, int t) {
    std::vector<uint16_t> px(size_t(s.rows * s.columns));
    for (int64_t j = 0; j < s.rows; ++j)
        for (int64_t i = 0; i < s.columns; ++i) px[size_t(j * s.columns + i)] = voxel(i, j, k, t);
    return px;
}

using TagWriter = std::function<void(gdcm::DataSet&, int t, int k)>;

/// @p volumes volumes of SLICES axial slices 2 mm apart, one file per image, written (and
/// numbered) slice-major so that neither file names nor instance numbers follow the volumes;
/// @p tag adds what tells volume t apart.
void writeClassic4D(const fs::path& dir, const Series& s, int volumes, const TagWriter& tag) {
    int n = 0;
    for (int k = SLICES - 1; k >= 0; --k)
        for (int t = 0; t < volumes; ++t, ++n) {
            Slice sl;
            sl.ipp = {-10.0, 20.0, 2.0 * k};
            sl.instance = n + 1;
            gdcm::DataSet ds = sliceDataSet(s, sl, planeOf(s, k, t));
            tag(ds, t, k);
            writeDataSet(dir / ("im" + std::to_string(n) + ".dcm"), ds);
        }
}

/// Volume @p volume of @p paths holds the voxels of the volume written @p written-th, in
/// slice order.
void expectVolume(const std::vector<std::string>& paths, int64_t volume, int written) {
    SCOPED_TRACE(str("volume ", volume));
    DicomOptions o;
    o.volume = volume;
    auto src = openDicom(paths, o);
    ASSERT_EQ(src->info().dims, (std::array<int64_t, 3>{5, 6, SLICES}));
    EXPECT_NEAR(src->info().spacingMm[2], 2.0, 1e-9);
    const std::vector<float> v = test::readAllPlanes(*src);
    for (int64_t k = 0; k < SLICES; ++k)
        for (int64_t j = 0; j < 6; ++j)
            for (int64_t i = 0; i < 5; ++i)
                ASSERT_EQ(v[size_t((k * 6 + j) * 5 + i)], float(voxel(i, j, k, written)))
                    << i << " " << j << " " << k;
}

class Dicom4D : public testing::Test {};

TEST_F(Dicom4D, TemporalPositionsAreVolumesInNumericOrder) {
    TempDir dir;
    Series s;
    s.modality = "MR";
    const char* tpi[] = {"10", "1", "2"};  // numeric order: written 1, 2, 0
    writeClassic4D(dir.path(), s, 3, [&](gdcm::DataSet& ds, int t, int) {
        putText(ds, 0x0020, 0x0100, gdcm::VR::IS, tpi[t]);
    });
    const DicomScanResult scan = scanDicom({dir.path().string()});
    ASSERT_EQ(scan.volumes.size(), 1u);
    const DicomSeriesSummary& v = scan.volumes[0];
    EXPECT_EQ(v.volumeCount(), 3u);
    EXPECT_THAT(v.splitBy, ElementsAre("temporal position"));
    EXPECT_EQ(v.dims, (std::array<int64_t, 3>{5, 6, SLICES}));
    EXPECT_EQ(v.slices, 3 * SLICES);
    EXPECT_EQ(v.problem, "");
    EXPECT_THAT(describeDicomScan(scan),
                HasSubstr("4D: 3 volumes of 5x6x4 by temporal position (0: temporal position 1; "
                          "1: temporal position 2; 2: temporal position 10)"));
    expectVolume({dir.path().string()}, 0, 1);
    expectVolume({dir.path().string()}, 1, 2);
    expectVolume({dir.path().string()}, 2, 0);

    DicomOptions o;
    o.volume = 1;
    EXPECT_EQ(openDicom({dir.path().string()}, o)->info().metadata.at("volume"),
              "1 of 3 (4D: temporal position 2)");
    const std::string none = errorOf([&] { openDicom({dir.path().string()}); });
    EXPECT_THAT(none, HasSubstr("is 4D: 3 volumes of 5x6x4 by temporal position"));
    EXPECT_THAT(none, HasSubstr("pick one with option 'volume' T (0..2)"));
    o.volume = 3;
    EXPECT_THAT(errorOf([&] { openDicom({dir.path().string()}, o); }),
                HasSubstr("option 'volume' 3 is not one of its 3 volumes (0..2)"));
}

TEST_F(Dicom4D, DiffusionVolumesByBValueThenGradientDirection) {
    TempDir dir;
    Series s;
    s.modality = "MR";
    // Written: b = 0 (no direction), b = 1000 along x, b = 1000 along y.
    const double b[] = {0, 1000, 1000};
    const std::vector<double> direction[] = {{}, {1, 0, 0}, {0, 1, 0}};
    writeClassic4D(dir.path(), s, 3, [&](gdcm::DataSet& ds, int t, int) {
        putBinary<double>(ds, 0x0018, 0x9087, gdcm::VR::FD, {b[t]});
        if (!direction[t].empty()) putBinary(ds, 0x0018, 0x9089, gdcm::VR::FD, direction[t]);
    });
    const DicomScanResult scan = scanDicom({dir.path().string()});
    ASSERT_EQ(scan.volumes.size(), 1u);
    EXPECT_THAT(scan.volumes[0].splitBy, ElementsAre("b-value", "gradient direction"));
    EXPECT_THAT(scan.volumes[0].volumeLabels,
                ElementsAre("b-value 0, gradient direction (none)",
                            "b-value 1000, gradient direction 0\\1\\0",
                            "b-value 1000, gradient direction 1\\0\\0"));
    expectVolume({dir.path().string()}, 0, 0);
    expectVolume({dir.path().string()}, 1, 2);
    expectVolume({dir.path().string()}, 2, 1);
}

TEST_F(Dicom4D, ATagUniqueToEveryImageDoesNotSplitTheSeries) {
    TempDir dir;
    Series s;
    s.modality = "MR";
    // AcquisitionNumber, tried before EchoNumbers, differs in every image: taken, it would
    // make eight volumes of one slice.
    writeClassic4D(dir.path(), s, 2, [&](gdcm::DataSet& ds, int t, int k) {
        putText(ds, 0x0020, 0x0012, gdcm::VR::IS, std::to_string(10 * k + t));
        putText(ds, 0x0018, 0x0086, gdcm::VR::IS, std::to_string(t + 1));
    });
    const DicomScanResult scan = scanDicom({dir.path().string()});
    ASSERT_EQ(scan.volumes.size(), 1u);
    EXPECT_THAT(scan.volumes[0].splitBy, ElementsAre("echo"));
    expectVolume({dir.path().string()}, 0, 0);
    expectVolume({dir.path().string()}, 1, 1);
}

TEST_F(Dicom4D, VendorPrivateTagsTellVolumesApart) {
    // Philips multi-phase ASL: PhaseNumber (2001,1008) under "Philips Imaging DD 001"; Siemens
    // diffusion: the b-value (0019,100C) under "SIEMENS MR HEADER", an odd-length creator that
    // is written padded with a space. Tags of another creator in the same block do not count.
    struct Vendor {
        uint16_t group, element;
        const char* creator;
        const char* splitBy;
    };
    for (const Vendor& v :
         {Vendor{0x2001, 0x1008, "Philips Imaging DD 001", "Philips phase number"},
          Vendor{0x0019, 0x100C, "SIEMENS MR HEADER", "b-value"}}) {
        SCOPED_TRACE(v.creator);
        for (const bool ownCreator : {true, false}) {
            TempDir dir;
            Series s;
            s.modality = "MR";
            writeClassic4D(dir.path(), s, 2, [&](gdcm::DataSet& ds, int t, int) {
                putText(ds, v.group, 0x0010, gdcm::VR::LO, ownCreator ? v.creator : "OTHER VENDOR");
                putText(ds, v.group, v.element, gdcm::VR::IS, std::to_string(100 * t + 1));
            });
            const DicomScanResult scan = scanDicom({dir.path().string()});
            ASSERT_EQ(scan.volumes.size(), 1u);
            if (!ownCreator) {
                EXPECT_EQ(scan.volumes[0].volumeCount(), 1u);
                EXPECT_THAT(scan.volumes[0].problem, HasSubstr("duplicate position"));
                continue;
            }
            EXPECT_THAT(scan.volumes[0].splitBy, ElementsAre(v.splitBy));
            expectVolume({dir.path().string()}, 0, 0);
            expectVolume({dir.path().string()}, 1, 1);
        }
    }
}

TEST_F(Dicom4D, ASinglePositionSeriesIsACineOfOneSliceVolumes) {
    TempDir dir;
    Series s;
    s.modality = "MR";
    for (int t = 0; t < 3; ++t) {
        Slice sl;
        sl.instance = t + 1;
        gdcm::DataSet ds = sliceDataSet(s, sl, planeOf(s, 0, t));
        putText(ds, 0x0020, 0x0012, gdcm::VR::IS, std::to_string(3 - t));
        writeDataSet(dir / ("c" + std::to_string(t) + ".dcm"), ds);
    }
    const DicomScanResult scan = scanDicom({dir.path().string()});
    ASSERT_EQ(scan.volumes.size(), 1u);
    EXPECT_THAT(scan.volumes[0].splitBy, ElementsAre("acquisition number"));
    ASSERT_EQ(scan.volumes[0].volumeCount(), 3u);
    EXPECT_EQ(scan.volumes[0].dims, (std::array<int64_t, 3>{5, 6, 1}));
    DicomOptions o;
    o.volume = 0;  // acquisition number 1: the image written last
    const std::vector<float> v = test::readAllPlanes(*openDicom({dir.path().string()}, o));
    EXPECT_EQ(v[7], float(voxel(2, 1, 0, 2)));
}

TEST_F(Dicom4D, DuplicatePositionsThatNoTagTellsApartStayAnError) {
    TempDir dir;
    Series s;
    writeClassic4D(dir.path(), s, 2, [](gdcm::DataSet&, int, int) {});
    const DicomScanResult scan = scanDicom({dir.path().string()});
    ASSERT_EQ(scan.volumes.size(), 1u);
    EXPECT_EQ(scan.volumes[0].volumeCount(), 1u);
    EXPECT_THAT(scan.volumes[0].problem, HasSubstr("duplicate position"));
    EXPECT_THAT(errorOf([&] { openDicom({dir.path().string()}); }),
                HasSubstr("duplicate position"));
}

/// An enhanced MR file of the frames @p frames ((slice, written volume) each); with
/// @p frameContent, each frame's FrameContentSequence gives TemporalPositionIndex t + 1,
/// InStackPositionNumber k + 1 and DimensionIndexValues (k + 1, t + 1).
void writeEnhanced(const fs::path& path, const Series& s, int instance,
                   const std::vector<std::pair<int, int>>& frames, bool frameContent) {
    gdcm::DataSet ds = baseDataSet(s, int64_t(frames.size()), instance);
    putText(ds, 0x0008, 0x0016, gdcm::VR::UI, "1.2.840.10008.5.1.4.1.1.4.1");
    gdcm::DataSet measures, orientation, shared;
    putText(measures, 0x0028, 0x0030, gdcm::VR::DS, dsValues({s.rowSpacing, s.colSpacing}));
    putText(orientation, 0x0020, 0x0037, gdcm::VR::DS, "1\\0\\0\\0\\1\\0");
    putSequence(shared, 0x0028, 0x9110, {measures});
    putSequence(shared, 0x0020, 0x9116, {orientation});
    putSequence(ds, 0x5200, 0x9229, {shared});
    std::vector<gdcm::DataSet> perFrame;
    std::vector<uint16_t> px;
    for (const auto& [k, t] : frames) {
        gdcm::DataSet position, content, item;
        putText(position, 0x0020, 0x0032, gdcm::VR::DS, dsValues({-10.0, 20.0, 2.0 * k}));
        putSequence(item, 0x0020, 0x9113, {position});
        if (frameContent) {
            putBinary<uint32_t>(content, 0x0020, 0x9128, gdcm::VR::UL, {uint32_t(t + 1)});
            putBinary<uint32_t>(content, 0x0020, 0x9057, gdcm::VR::UL, {uint32_t(k + 1)});
            putBinary<uint32_t>(content, 0x0020, 0x9157, gdcm::VR::UL,
                                {uint32_t(k + 1), uint32_t(t + 1)});
            putSequence(item, 0x0020, 0x9111, {content});
        }
        perFrame.push_back(item);
        const auto p = planeOf(s, k, t);
        px.insert(px.end(), p.begin(), p.end());
    }
    putSequence(ds, 0x5200, 0x9230, perFrame);
    putPixels(ds, px);
    writeDataSet(path, ds);
}

TEST_F(Dicom4D, EnhancedFramesByTemporalPositionIndex) {
    TempDir dir;
    Series s;
    s.modality = "MR";
    std::vector<std::pair<int, int>> frames;  // interleaved: slice-major
    for (int k = 0; k < SLICES; ++k)
        for (int t = 0; t < 2; ++t) frames.push_back({k, t});
    writeEnhanced(dir / "enhanced.dcm", s, 1, frames, true);
    const DicomScanResult scan = scanDicom({dir.path().string()});
    ASSERT_EQ(scan.volumes.size(), 1u);
    // InStackPositionNumber is a function of the position and DimensionIndexValues' second
    // entry repeats the temporal position: neither joins the key.
    EXPECT_THAT(scan.volumes[0].splitBy, ElementsAre("temporal position"));
    expectVolume({dir.path().string()}, 0, 0);
    expectVolume({dir.path().string()}, 1, 1);
}

TEST_F(Dicom4D, MultiFrameFilesThatNothingElseTellsApartAreVolumesByFile) {
    TempDir dir;
    Series s;
    s.modality = "MR";
    for (int t = 0; t < 2; ++t) {
        std::vector<std::pair<int, int>> frames;
        for (int k = SLICES - 1; k >= 0; --k) frames.push_back({k, t});
        writeEnhanced(dir / (t ? "a.dcm" : "b.dcm"), s, t + 1, frames, false);
    }
    const DicomScanResult scan = scanDicom({dir.path().string()});
    ASSERT_EQ(scan.volumes.size(), 1u);
    EXPECT_THAT(scan.volumes[0].splitBy, ElementsAre("file"));
    EXPECT_THAT(scan.volumes[0].volumeLabels, ElementsAre("file " + (dir / "a.dcm").string(),
                                                          "file " + (dir / "b.dcm").string()));
    expectVolume({dir.path().string()}, 0, 1);
    expectVolume({dir.path().string()}, 1, 0);
    // Each file on its own is a 3D volume.
    EXPECT_EQ(openDicom({(dir / "a.dcm").string()})->info().dims[2], SLICES);
}

TEST(DicomVolumeSplit, KeyValuesHaveATotalOrder) {
    using dicomdetail::compareKeyValues;
    EXPECT_LT(compareKeyValues("2", "10"), 0);             // numbers numerically
    EXPECT_LT(compareKeyValues("10", "1a"), 0);            // numbers before text
    EXPECT_LT(compareKeyValues("CONTROL", "LABEL"), 0);    // text lexicographically
    EXPECT_LT(compareKeyValues("0\\1\\0", "1\\0\\0"), 0);  // component by component
    EXPECT_LT(compareKeyValues("1\\0", "1\\0\\0"), 0);
    EXPECT_EQ(compareKeyValues("1000", "1000.0"), 0);
    std::vector<std::string> v{"1a", "10", "2", "", "-3"};
    std::sort(v.begin(), v.end(), [](const std::string& a, const std::string& b) {
        return compareKeyValues(a, b) < 0;
    });
    EXPECT_THAT(v, ElementsAre("-3", "2", "10", "", "1a"));
    // A strict weak order over every triple of mixed values (comparing numbers numerically and
    // all else as text would make cycles such as 2 < 10 < 1a < 2), so std::sort is defined.
    const std::vector<std::string> values{"",     "0",    "-0",  "2",       "10",      "1a",
                                          "a",    "B",    "1e3", "1000",    "nan",     "inf",
                                          "1\\0", "1\\2", "1\\", "0\\1\\0", "CONTROL", " 5"};
    auto sign = [](int c) { return (c > 0) - (c < 0); };
    for (const auto& a : values)
        for (const auto& b : values) {
            ASSERT_EQ(sign(compareKeyValues(a, b)), -sign(compareKeyValues(b, a))) << a << " " << b;
            for (const auto& c : values) {
                if (compareKeyValues(a, b) <= 0 && compareKeyValues(b, c) <= 0) {
                    ASSERT_LE(compareKeyValues(a, c), 0) << a << " " << b << " " << c;
                }
            }
        }
}

TEST(DicomVolumeSplit, OnlyCandidatesThatSeparateSharedPositionsJoinTheKey) {
    using dicomdetail::splitVolumes;
    using dicomdetail::VolumeCandidate;
    // Three positions (the last two within the tolerance of each other), two images each.
    const std::vector<double> at{0, 0, 1, 1, 2, 2.005};
    const VolumeCandidate constant{"constant", {"1", "1", "1", "1", "1", "1"}};
    const VolumeCandidate slice{"slice", {"1", "1", "2", "2", "3", "3"}};
    const VolumeCandidate unique{"unique", {"1", "2", "3", "4", "5", "6"}};
    const VolumeCandidate phase{"phase", {"b", "a", "a", "b", "b", "a"}};
    const auto split = splitVolumes(at, {constant, slice, unique, phase}, 0.01);
    EXPECT_THAT(split.by, ElementsAre("phase"));
    ASSERT_EQ(split.volumes.size(), 2u);
    EXPECT_THAT(split.volumes[0], ElementsAre(1, 2, 5));
    EXPECT_THAT(split.volumes[1], ElementsAre(0, 3, 4));
    EXPECT_THAT(split.labels, ElementsAre("phase a", "phase b"));
    // Nothing separates them: one volume, for the geometry to report.
    const auto none = splitVolumes(at, {constant, slice, unique}, 0.01);
    EXPECT_TRUE(none.by.empty());
    ASSERT_EQ(none.volumes.size(), 1u);
    EXPECT_EQ(none.volumes[0].size(), 6u);
}

// --- real multi-volume series against dcm2niix ---------------------------------------------------

struct RealSeries {
    std::string name;
    std::string reference;  ///< dcm2niix's NIfTI, in ref/
    std::array<int64_t, 3> dims;
    std::vector<int64_t> refVolume;  ///< the reference's volume of each of ours
    double scale = 1.0;              ///< ours = scale x reference (1: identical)
};

std::vector<int64_t> identity(int64_t n) {
    std::vector<int64_t> v(static_cast<size_t>(n));
    for (int64_t i = 0; i < n; ++i) v[size_t(i)] = i;
    return v;
}

/// Every volume of @p r converted from its DICOM folder holds the reference's values at the
/// same world positions.
void expectMatchesReference(const RealSeries& r) {
    SCOPED_TRACE(r.name);
    const fs::path dir = test::dataDir() / "dicom_4d_dcmqa" / r.name;
    const DicomScanResult scan = scanDicom({(dir / "dicom").string()});
    ASSERT_EQ(scan.volumes.size(), 1u);
    ASSERT_EQ(scan.volumes[0].volumeCount(), r.refVolume.size());
    EXPECT_EQ(scan.volumes[0].dims, r.dims);
    EXPECT_EQ(scan.volumes[0].problem, "");
    for (size_t t = 0; t < r.refVolume.size(); ++t) {
        SCOPED_TRACE(str("volume ", t));
        InputOptions o;
        o.dicom.volume = int64_t(t);
        o.raw.volume = r.refVolume[t];
        auto dicom = openInput({(dir / "dicom").string()}, o);
        auto nifti = openInput({(dir / "ref" / r.reference).string()}, o);
        ASSERT_EQ(dicom->info().dims, r.dims);
        const double scale = r.scale;
        const test::WorldComparison c =
            test::compareAtWorldPositions(*dicom, *nifti, [scale](float ours, float ref) {
                if (scale == 1.0) return ours == ref;
                return std::fabs(double(ours) - scale * double(ref)) <=
                       1e-5 * std::fabs(double(ours)) + 1e-4;
            });
        EXPECT_EQ(c.outside, 0);
        EXPECT_LT(c.maxOffGridMm, 1e-3);
        EXPECT_EQ(c.differing, 0) << "of " << c.voxels;
    }
}

TEST_F(Dicom4D, RealMultiVolumeSeriesMatchDcm2niixVolumeByVolume) {
    VOLCAST_REQUIRE_DATA("dicom_4d_dcmqa");
    // provenance.txt there: what tells each series' volumes apart, and dcm2niix's order. Ours
    // is the order of the tags, so the same pCASL acquisition gives the same volume numbers
    // exported classic or enhanced (dcm2niix orders its enhanced export C1 C2 C3 L1 L2 L3).
    // The Philips references hold dcm2niix's Philips "floating point" values; volcast's are
    // the standard RescaleSlope ones, proportional to them: by ScaleSlope (2005,100E) for the
    // ASL series; by RescaleSlope x ScaleSlope for the pCASL ones (stored x 1 / ScaleSlope in
    // the reference's scl_slope).
    const double pcasl = 1.33870573870573 * 3.43251e-05;
    const std::vector<RealSeries> series{
        {"ge_epi_classic", "GE_Brain_Routine_4.nii", {64, 64, 8}, identity(16)},
        {"siemens_epi_enh", "Siemens_REST1_w_SMS_PF7-8_6.nii", {64, 64, 6}, identity(4)},
        {"siemens_epi_mosaic", "Siemens_ax_asc_35sl_6.nii", {64, 64, 35}, identity(2)},
        {"philips_asl_classic",
         "301_ASL_MultiPhase_classic.nii",
         {80, 80, 6},
         identity(8),
         5.875543594360352},
        {"philips_pcasl_classic",
         "1903_WIP_SOURCE_-_3DpCASL_cl.nii.gz",
         {96, 96, 40},
         identity(6),
         pcasl},
        {"philips_pcasl_enh",
         "1903_WIP_SOURCE_-_3DpCASL_enh.nii.gz",
         {96, 96, 40},
         {0, 3, 1, 4, 2, 5},
         pcasl},
    };
    for (const RealSeries& r : series) expectMatchesReference(r);
}

TEST_F(Dicom4D, CliInfoListsTheVolumesAndConvertNeedsOne) {
    VOLCAST_REQUIRE_DATA("dicom_4d_dcmqa/ge_epi_classic");
    const fs::path dir = test::dataDir() / "dicom_4d_dcmqa" / "ge_epi_classic" / "dicom";
    const test::CommandResult info = test::volcastCommand("info " + q(dir));
    EXPECT_EQ(info.exitCode, 0) << info.output;
    EXPECT_THAT(info.output, HasSubstr("4D: 16 volumes of 64x64x8 by temporal position"));
    EXPECT_THAT(info.output, HasSubstr("128 files: 16 volumes (1 4D series)"));
    // ... and describes volume 0 as convert reads it.
    EXPECT_THAT(info.output, HasSubstr("(dicom, int16)"));
    EXPECT_THAT(info.output, HasSubstr("dims:         64 x 64 x 8 voxels"));
    EXPECT_THAT(info.output, HasSubstr("volume: 0 of 16 (4D: temporal position 1)"));
    const test::CommandResult last = test::volcastCommand("info " + q(dir) + " --volume 15");
    EXPECT_THAT(last.output, HasSubstr("volume: 15 of 16 (4D: temporal position 16)"));

    TempDir out;
    test::expectConvertRefused(dir, out / "s.volcast", "pick one with --volume T (0..15)");
    const test::CommandResult r =
        test::volcastCommand("convert " + q(dir) + " --volume 15 -q -o " + q(out / "s.volcast"));
    ASSERT_EQ(r.exitCode, 0) << r.output;
    const store::StoreManifest m = store::StoreReader(out / "s.volcast").manifest();
    EXPECT_EQ(m.dims, (std::array<int64_t, 3>{64, 64, 8}));
    EXPECT_EQ(m.metadata.at("volume"), "15 of 16 (4D: temporal position 16)");
    EXPECT_EQ(m.metadata.at("fileCount"), "8");
}

}  // namespace
}  // namespace volcast
