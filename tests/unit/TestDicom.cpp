// DICOM reader: synthetic series written with GDCM in a TempDir (geometry errors, tilt,
// rescale, MONOCHROME1, padding, multi-frame, bad slices) and the real data in shared/data
// (transfer syntaxes, 12-bit masking, broken files, a real CT and an oblique MR series).

#include "converters/OpenInput.h"
#include "converters/dicom/Codestream.h"
#include "converters/dicom/Csa.h"
#include "converters/dicom/DicomReader.h"
#include "converters/dicom/Rle.h"

#include "DicomFixture.h"
#include "TestSupport.h"
#include "core/Error.h"
#include "store/StoreReader.h"

#include <gdcmDataSet.h>
#include <gdcmFile.h>
#include <gdcmImageReader.h>
#include <gdcmItem.h>
#include <gdcmPrivateTag.h>
#include <gdcmReader.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmWriter.h>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iterator>
#include <map>
#include <numbers>
#include <optional>
#include <random>
#include <sstream>

namespace volcast {
namespace {

namespace fs = std::filesystem;
using test::q;
using test::TempDir;
using testing::HasSubstr;

using namespace dicomfixture;

std::vector<float> readAll(const std::vector<std::string>& paths, const DicomOptions& o = {}) {
    auto src = openDicom(paths, o);
    return test::readAllPlanes(*src);
}

constexpr auto world = test::worldPosition;

using test::errorOf;

/// A 15-degree gantry tilt: the image plane is tilted, the table (the positions) moves along
/// z by 3 mm a slice. Four slices of 5 x 6.
constexpr double TILT = 15.0 * std::numbers::pi / 180.0;
void writeTiltedSeries(const fs::path& dir, const Series& s) {
    for (int k = 0; k < 4; ++k) {
        Slice sl;
        sl.iop = {1, 0, 0, 0, std::cos(TILT), -std::sin(TILT)};
        sl.ipp = {-5.0, 7.0, 3.0 * k};
        sl.instance = k + 1;
        writeSlice(dir / ("t" + std::to_string(k) + ".dcm"), s, sl, k);
    }
}
/// Where voxel (2, 3, k) of the tilted series lies: its slice's position plus 2 columns and
/// 3 rows along the tilted orientation.
Vec3 tiltedVoxel(int k) {
    return {-5.0 + 2 * 0.8, 7.0 + 3 * 0.5 * std::cos(TILT), 3.0 * k - 3 * 0.5 * std::sin(TILT)};
}

/// Two CT slices with PixelPaddingValue -2000 and PixelPaddingRangeLimit -1990: the first
/// row's five voxels are padding (-2000 .. -1992), voxel 5 is -1989, just outside the range.
void writePaddedSlices(const fs::path& dir, Series s) {
    s.padding = -2000;
    for (int k = 0; k < 2; ++k) {
        gdcm::DataSet ds = baseDataSet(s, 1, k + 1);
        putText(ds, 0x0020, 0x0032, gdcm::VR::DS, dsValues({0, 0, double(k)}));
        putText(ds, 0x0020, 0x0037, gdcm::VR::DS, "1\\0\\0\\0\\1\\0");
        putText(ds, 0x0028, 0x0030, gdcm::VR::DS, "1\\1");
        putText(ds, 0x0028, 0x1052, gdcm::VR::DS, "-1024");
        putText(ds, 0x0028, 0x1053, gdcm::VR::DS, "1");
        putUS(ds, 0x0028, 0x0121, uint16_t(int16_t(-1990)), gdcm::VR::SS);
        auto px = slicePixels(s, k);
        for (int i = 0; i < 5; ++i) px[size_t(i)] = uint16_t(int16_t(-2000 + 2 * i));
        px[5] = uint16_t(int16_t(-1989));
        putPixels(ds, px);
        writeDataSet(dir / ("p" + std::to_string(k) + ".dcm"), ds);
    }
}

/// A structured report: DICOM, no pixel data.
void writeStructuredReport(const fs::path& path) {
    gdcm::DataSet sr;
    putText(sr, 0x0008, 0x0016, gdcm::VR::UI, "1.2.840.10008.5.1.4.1.1.88.11");
    putText(sr, 0x0008, 0x0018, gdcm::VR::UI, "1.2.826.0.1.3680043.9.7777.99");
    putText(sr, 0x0008, 0x0060, gdcm::VR::CS, "SR");
    putText(sr, 0x0020, 0x000E, gdcm::VR::UI, "1.2.826.0.1.3680043.9.7777.3");
    writeDataSet(path, sr);
}

/// `volcast convert ARGS -o OUT -q`, which must succeed; the store it wrote.
store::StoreManifest convertCli(const std::string& args, const fs::path& out) {
    const test::CommandResult r = test::volcastCommand("convert " + args + " -q -o " + q(out));
    EXPECT_EQ(r.exitCode, 0) << r.output;
    return store::StoreReader(out).manifest();
}

/// M * (i, j, k, 1) for a row-major 4x4 affine.
Vec3 apply(const std::array<double, 16>& m, double i, double j, double k) {
    Vec3 p{};
    for (int r = 0; r < 3; ++r)
        p[size_t(r)] = m[size_t(4 * r)] * i + m[size_t(4 * r + 1)] * j + m[size_t(4 * r + 2)] * k +
                       m[size_t(4 * r + 3)];
    return p;
}

class Dicom : public testing::Test {};

// --- synthetic series ----------------------------------------------------------------------------

TEST_F(Dicom, OrdersSlicesByPositionWithSpacingFromPositions) {
    TempDir dir;
    Series s;
    writeAxialSeries(dir.path(), s, {12.0, 14.5, 17.0, 19.5});
    auto src = openDicom({dir.path().string()});
    const VolumeInfo& info = src->info();
    EXPECT_EQ(info.dims, (std::array<int64_t, 3>{5, 6, 4}));
    EXPECT_DOUBLE_EQ(info.spacingMm[0], 0.8);   // PixelSpacing[1]: along a row
    EXPECT_DOUBLE_EQ(info.spacingMm[1], 0.5);   // PixelSpacing[0]: down a column
    EXPECT_NEAR(info.spacingMm[2], 2.5, 1e-9);  // positions, not SpacingBetweenSlices 0.625
    EXPECT_EQ(info.originMm, (Vec3{-10, 20, 12}));
    EXPECT_EQ(info.direction, (std::array<double, 9>{1, 0, 0, 0, 1, 0, 0, 0, 1}));
    EXPECT_EQ(info.format, "dicom");
    EXPECT_EQ(info.units, "HU");
    EXPECT_EQ(info.dtype, DType::Int16);
    EXPECT_EQ(info.metadata.at("frame"), "LPS");
    EXPECT_EQ(info.metadata.at("seriesUid"), s.uid);
    EXPECT_EQ(info.metadata.at("windowCenter"), "40");
    EXPECT_EQ(info.metadata.at("fileCount"), "4");
    EXPECT_EQ(info.metadata.at("fileListDigest").size(), 16u);
    for (const auto& [key, value] : info.metadata) {
        EXPECT_THAT(value, testing::Not(HasSubstr("Secret"))) << key;
        EXPECT_THAT(value, testing::Not(HasSubstr("12345"))) << key;
    }
    const auto v = test::readAllPlanes(*src);
    for (int64_t k = 0; k < 4; ++k)
        for (int64_t j = 0; j < 6; ++j)
            for (int64_t i = 0; i < 5; ++i)
                ASSERT_EQ(v[size_t((k * 6 + j) * 5 + i)], float(stored(i, j, k) - 1024))
                    << i << " " << j << " " << k;

    // The scan lists the files in slice order, not by name or InstanceNumber.
    const auto scan = scanDicom({dir.path().string()});
    ASSERT_EQ(scan.volumes.size(), 1u);
    EXPECT_EQ(fs::path(scan.volumes[0].files.front()).filename(), "IM4.dcm");
    EXPECT_EQ(scan.volumes[0].slices, 4);
    EXPECT_TRUE(scan.volumes[0].problem.empty());
}

TEST_F(Dicom, StreamsInAnyChunkSizeAndRewinds) {
    TempDir dir;
    Series s;
    std::vector<double> z;
    for (int k = 0; k < 11; ++k) z.push_back(2.0 * k);
    writeAxialSeries(dir.path(), s, z);
    const auto whole = readAll({dir.path().string()});
    DicomOptions o;
    o.lookAheadPlanes = 3;
    auto src = openDicom({dir.path().string()}, o);
    const size_t plane = 30;
    std::vector<float> got(whole.size());
    int64_t z0 = 0;
    for (int64_t count : {1, 4, 2, 3, 1}) {
        src->readPlanes(count, got.data() + size_t(z0) * plane);
        z0 += count;
        EXPECT_EQ(src->nextPlane(), z0);
    }
    EXPECT_EQ(got, whole);
    src->rewind();
    std::vector<float> first(plane);
    src->readPlanes(1, first.data());
    EXPECT_TRUE(std::equal(first.begin(), first.end(), whole.begin()));
}

TEST_F(Dicom, MissingSliceIsAnErrorUnlessFilled) {
    TempDir dir;
    Series s;
    s.padding = -2000;
    writeAxialSeries(dir.path(), s, {0.0, 3.0, 9.0, 12.0});
    const std::string err = errorOf([&] { openDicom({dir.path().string()}); });
    EXPECT_THAT(err, HasSubstr("missing slice"));
    EXPECT_THAT(err, HasSubstr("IM2.dcm"));  // the slice after the gap (z = 9)
    EXPECT_THAT(scanDicom({dir.path().string()}).volumes.at(0).problem, HasSubstr("missing slice"));

    DicomOptions o;
    o.fillMissingSlices = true;
    auto src = openDicom({dir.path().string()}, o);
    EXPECT_EQ(src->info().dims[2], 5);
    EXPECT_NEAR(src->info().spacingMm[2], 3.0, 1e-9);
    ASSERT_TRUE(src->info().backgroundHint);
    const auto v = test::readAllPlanes(*src);
    for (size_t i = 0; i < 30; ++i) EXPECT_EQ(v[2 * 30 + i], float(*src->info().backgroundHint));
    EXPECT_EQ(v[3 * 30], float(stored(0, 0, 2) - 1024));
}

TEST_F(Dicom, AGapWiderThanTheSeriesIsNotFilled) {
    // 4 slices 3 mm apart and one 3 km away: filling would make a million background slices.
    TempDir dir;
    Series s;
    writeAxialSeries(dir.path(), s, {0.0, 3.0, 6.0, 9.0, 3e6});
    DicomOptions o;
    o.fillMissingSlices = true;
    const std::string err = errorOf([&] { openDicom({dir.path().string()}, o); });
    EXPECT_THAT(err, HasSubstr("would need 999996 missing slices, more than the 5 the series has"));
}

TEST_F(Dicom, DuplicatePositionIsAnError) {
    TempDir dir;
    Series s;
    writeAxialSeries(dir.path(), s, {0.0, 2.0, 2.0, 4.0});
    EXPECT_THAT(errorOf([&] { openDicom({dir.path().string()}); }),
                HasSubstr("duplicate position"));
}

TEST_F(Dicom, NonUniformSpacingIsAnError) {
    TempDir dir;
    Series s;
    writeAxialSeries(dir.path(), s, {0.0, 2.0, 4.0, 6.5, 8.5});
    const std::string err = errorOf([&] { openDicom({dir.path().string()}); });
    EXPECT_THAT(err, HasSubstr("non-uniform spacing"));
    EXPECT_THAT(err, HasSubstr("IM2.dcm"));

    // Within the tolerance (1% of the spacing): accepted.
    TempDir ok;
    writeAxialSeries(ok.path(), s, {0.0, 2.0, 4.01, 6.0, 8.0});
    EXPECT_NO_THROW(openDicom({ok.path().string()}));
}

TEST_F(Dicom, GantryTiltIsRepresentedExactlyInDirection) {
    TempDir dir;
    writeTiltedSeries(dir.path(), Series{});
    auto src = openDicom({dir.path().string()});
    const VolumeInfo& info = src->info();
    EXPECT_NEAR(info.spacingMm[2], 3.0, 1e-9);
    EXPECT_NEAR(info.direction[2], 0.0, 1e-12);  // third column: the step, (0, 0, 1)
    EXPECT_NEAR(info.direction[5], 0.0, 1e-12);
    EXPECT_NEAR(info.direction[8], 1.0, 1e-12);
    EXPECT_NEAR(info.direction[4], std::cos(TILT), 1e-9);  // second column: IOP's column
    EXPECT_NEAR(info.direction[7], -std::sin(TILT), 1e-9);
    EXPECT_NEAR(std::stod(info.metadata.at("sliceAxisTiltDeg")), 15.0, 1e-6);
    // Every voxel lands where its slice's ImagePositionPatient and orientation put it.
    for (int k = 0; k < 4; ++k) {
        const Vec3 p = world(info, 2, 3, k);
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(p[size_t(c)], tiltedVoxel(k)[size_t(c)], 1e-9);
    }
    EXPECT_EQ(info.dims[2], 4);  // not resampled
}

TEST_F(Dicom, GantryTiltSurvivesIntoTheStoreTransformOfEveryLevel) {
    TempDir dir;
    fs::create_directories(dir / "in");
    Series s;  // large enough for a pyramid of 8^3 bricks
    s.rows = 20;
    s.columns = 18;
    writeTiltedSeries(dir / "in", s);
    const store::StoreManifest m = convertCli(q(dir / "in") + " --brick-size 8", dir / "t.volcast");
    ASSERT_GE(m.levels.size(), 2u);
    EXPECT_EQ(m.dims[2], 4);
    for (int k = 0; k < 4; ++k) {
        const Vec3 p = apply(m.levels[0].indexToWorld, 2, 3, k);
        for (int c = 0; c < 3; ++c)
            EXPECT_NEAR(p[size_t(c)], tiltedVoxel(k)[size_t(c)], 1e-9) << "slice " << k;
    }
    // Level 1's voxel (1, 1, 1) is the 2x2x2 box of level-0 voxels 2..3: centred at 2.5.
    const Vec3 coarse = apply(m.levels[1].indexToWorld, 1, 1, 1);
    const Vec3 fine = apply(m.levels[0].indexToWorld, 2.5, 2.5, 2.5);
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(coarse[size_t(c)], fine[size_t(c)], 1e-9);
    EXPECT_NEAR(std::stod(m.metadata.at("sliceAxisTiltDeg")), 15.0, 1e-6);
}

TEST_F(Dicom, PerSliceRescale) {
    TempDir dir;
    Series s;
    const double slopes[3] = {1.0, 2.5, 0.5};
    for (int k = 0; k < 3; ++k) {
        Slice sl;
        sl.ipp = {0, 0, double(k)};
        sl.slope = slopes[k];
        sl.intercept = -100.0 * k;
        sl.instance = k + 1;
        writeSlice(dir / ("r" + std::to_string(k) + ".dcm"), s, sl, k);
    }
    auto src = openDicom({dir.path().string()});
    EXPECT_EQ(src->info().dtype, DType::Float32);
    const auto v = test::readAllPlanes(*src);
    for (int k = 0; k < 3; ++k)
        EXPECT_FLOAT_EQ(v[size_t(k * 30 + 7)], float(slopes[k] * stored(2, 1, k) - 100.0 * k));

    // Slope 1 with integer intercepts that differ: still the stored type.
    TempDir ints;
    for (int k = 0; k < 3; ++k) {
        Slice sl;
        sl.ipp = {0, 0, double(k)};
        sl.intercept = -1024 + k;
        sl.instance = k + 1;
        writeSlice(ints / ("r" + std::to_string(k) + ".dcm"), s, sl, k);
    }
    auto src2 = openDicom({ints.path().string()});
    EXPECT_EQ(src2->info().dtype, DType::Int16);
    EXPECT_EQ(test::readAllPlanes(*src2)[2 * 30], float(stored(0, 0, 2) - 1024 + 2));
}

TEST_F(Dicom, Int16WithAnInterceptKeepsInt16AndSaturatesTheExtremes) {
    // int16 stored with intercept -1024 (the GE CT case): the rescaled range exceeds int16
    // only below -32768 HU, which no scanner measures; those values saturate.
    TempDir dir;
    Series s;
    Slice sl;
    sl.intercept = -1024;
    auto px = slicePixels(s, 0);
    px[0] = uint16_t(int16_t(-32768));
    px[1] = uint16_t(int16_t(32767));
    writeSlice(dir / "a.dcm", s, sl, px);
    auto src = openDicom({dir.path().string()});
    EXPECT_EQ(src->info().dtype, DType::Int16);
    const auto v = test::readAllPlanes(*src);
    EXPECT_EQ(v[0], -32768.0f);  // -33792 saturated (with a warning)
    EXPECT_EQ(v[1], 31743.0f);
    EXPECT_EQ(v[2], float(stored(2, 0, 0) - 1024));

    // uint16 12-bit with intercept -1024 becomes int16, exactly.
    TempDir u;
    s.isSigned = false;
    s.bitsStored = 12;
    px[0] = 4095;
    px[1] = 0;
    writeSlice(u / "a.dcm", s, sl, px);
    auto src2 = openDicom({u.path().string()});
    EXPECT_EQ(src2->info().dtype, DType::Int16);
    const auto w = test::readAllPlanes(*src2);
    EXPECT_EQ(w[0], 3071.0f);
    EXPECT_EQ(w[1], -1024.0f);
}

TEST_F(Dicom, Monochrome1IsInvertedOverTheStoredRange) {
    TempDir dir;
    Series s;
    s.modality = "MR";
    s.photometric = "MONOCHROME1";
    s.bitsStored = 12;
    s.isSigned = false;
    writeAxialSeries(dir.path(), s, {0.0, 1.0});
    const auto v = readAll({dir.path().string()});
    for (int64_t k = 0; k < 2; ++k)
        for (int64_t i = 0; i < 30; ++i)
            ASSERT_EQ(v[size_t(k * 30 + i)], float(4095 - stored(i % 5, i / 5, k)));
}

TEST_F(Dicom, PaddingBecomesTheBackgroundHint) {
    TempDir dir;
    writePaddedSlices(dir.path(), Series{});
    auto src = openDicom({dir.path().string()});
    ASSERT_TRUE(src->info().backgroundHint);
    EXPECT_EQ(*src->info().backgroundHint, -3024.0);
    const auto v = test::readAllPlanes(*src);
    for (int i = 0; i < 5; ++i) EXPECT_EQ(v[size_t(i)], -3024.0f);
    EXPECT_EQ(v[5], float(-1989 - 1024));  // just outside the padding range: a value
    EXPECT_EQ(v[6], float(stored(1, 1, 0) - 1024));
}

TEST_F(Dicom, PaddingIsTheStoresInactiveBackground) {
    TempDir dir;
    fs::create_directories(dir / "in");
    writePaddedSlices(dir / "in", Series{});
    const store::StoreManifest m = convertCli(q(dir / "in"), dir / "p.volcast");
    ASSERT_TRUE(m.background);
    EXPECT_EQ(*m.background, -3024.0);
    EXPECT_EQ(m.levels[0].activeVoxels, 2 * (30 - 5));  // the padding alone is inactive
    const auto density = store::StoreReader(dir / "p.volcast").readLevel(0, store::Channel::Density);
    ASSERT_EQ(density.size(), 60u);
    for (int k = 0; k < 2; ++k) {
        for (int i = 0; i < 5; ++i) EXPECT_EQ(density[size_t(30 * k + i)], -3024.0f);
        EXPECT_EQ(density[size_t(30 * k + 5)], float(-1989 - 1024));
    }
}

TEST_F(Dicom, EnhancedMultiFrameWithPerFrameGroups) {
    TempDir dir;
    Series s;
    s.modality = "MR";
    const int frames = 4;
    gdcm::DataSet ds = baseDataSet(s, frames, 1);
    gdcm::DataSet measures;
    putText(measures, 0x0028, 0x0030, gdcm::VR::DS, "0.5\\0.8");
    putText(measures, 0x0018, 0x0050, gdcm::VR::DS, "9");
    gdcm::DataSet orientation;
    putText(orientation, 0x0020, 0x0037, gdcm::VR::DS, "1\\0\\0\\0\\1\\0");
    gdcm::DataSet shared;
    putSequence(shared, 0x0028, 0x9110, {measures});
    putSequence(shared, 0x0020, 0x9116, {orientation});
    putSequence(ds, 0x5200, 0x9229, {shared});
    std::vector<gdcm::DataSet> perFrame;
    std::vector<uint16_t> px;
    for (int f = 0; f < frames; ++f) {
        // Frames stored from top to bottom (z = 6, 4, 2, 0), each with its own rescale.
        gdcm::DataSet position, transform, item;
        putText(position, 0x0020, 0x0032, gdcm::VR::DS, dsValues({1, 2, 6.0 - 2.0 * f}));
        putText(transform, 0x0028, 0x1052, gdcm::VR::DS, dsValues({10.0 * f}));
        putText(transform, 0x0028, 0x1053, gdcm::VR::DS, "1");
        putSequence(item, 0x0020, 0x9113, {position});
        putSequence(item, 0x0028, 0x9145, {transform});
        perFrame.push_back(item);
        const auto p = slicePixels(s, f);
        px.insert(px.end(), p.begin(), p.end());
    }
    putSequence(ds, 0x5200, 0x9230, perFrame);
    putPixels(ds, px);
    writeDataSet(dir / "enhanced.dcm", ds);

    auto src = openDicom({(dir / "enhanced.dcm").string()});
    const VolumeInfo& info = src->info();
    EXPECT_EQ(info.dims, (std::array<int64_t, 3>{5, 6, 4}));
    EXPECT_NEAR(info.spacingMm[2], 2.0, 1e-9);
    EXPECT_EQ(info.originMm, (Vec3{1, 2, 0}));
    EXPECT_EQ(info.dtype, DType::Int16);
    const auto v = test::readAllPlanes(*src);
    for (int k = 0; k < 4; ++k) {
        const int f = 3 - k;  // plane k (z = 2k) is frame 3 - k
        EXPECT_EQ(v[size_t(k * 30 + 6)], float(stored(1, 1, f) + 10 * f)) << k;
    }

    // The same file with one frame in another orientation: an error naming the frame.
    gdcm::DataSet tilted;
    putText(tilted, 0x0020, 0x0037, gdcm::VR::DS, "0\\1\\0\\0\\0\\-1");
    gdcm::DataSet item = perFrame[2];
    putSequence(item, 0x0020, 0x9116, {tilted});
    perFrame[2] = item;
    putSequence(ds, 0x5200, 0x9230, perFrame);
    writeDataSet(dir / "mixed.dcm", ds);
    const std::string err = errorOf([&] { openDicom({(dir / "mixed.dcm").string()}); });
    EXPECT_THAT(err, HasSubstr("mixed orientations"));
    EXPECT_THAT(err, HasSubstr("mixed.dcm frame 3"));
}

TEST_F(Dicom, FolderWithSeveralSeriesAndOtherFiles) {
    TempDir dir;
    Series a, b;
    b.uid = "1.2.826.0.1.3680043.9.7777.2";
    b.seriesNumber = "4";
    fs::create_directories(dir / "a" / "deep");
    fs::create_directories(dir / "b");
    writeAxialSeries(dir / "a" / "deep", a, {0.0, 1.0, 2.0});
    writeAxialSeries(dir / "b", b, {0.0, 1.5});
    std::ofstream(dir / "README.txt") << "not DICOM\n";
    writeStructuredReport(dir / "report.dcm");

    const auto scan = scanDicom({dir.path().string()});
    EXPECT_EQ(scan.files, 7);
    EXPECT_EQ(scan.nonDicomFiles, 1);
    EXPECT_EQ(scan.nonImageObjects, 1);
    ASSERT_EQ(scan.volumes.size(), 2u);
    EXPECT_EQ(scan.volumes[0].seriesUid, a.uid);  // series number 3 before 4
    EXPECT_EQ(scan.volumes[1].dims, (std::array<int64_t, 3>{5, 6, 2}));
    const std::string table = describeDicomScan(scan);
    EXPECT_THAT(table, HasSubstr(a.uid));
    EXPECT_THAT(table, HasSubstr("5x6x2"));

    const std::string err = errorOf([&] { openDicom({dir.path().string()}); });
    EXPECT_THAT(err, HasSubstr("2 volumes found"));
    EXPECT_THAT(err, HasSubstr("option 'series'"));
    EXPECT_THAT(err, HasSubstr(b.uid));
    DicomOptions o;
    o.series = b.uid;
    EXPECT_EQ(openDicom({dir.path().string()}, o)->info().dims[2], 2);
    o.series = "0";
    EXPECT_EQ(openDicom({dir.path().string()}, o)->info().dims[2], 3);
    o.series = "1.2.3.4";
    EXPECT_THAT(errorOf([&] { openDicom({dir.path().string()}, o); }), HasSubstr("no volume"));

    // Files can be given one by one as well.
    std::vector<std::string> files;
    for (const auto& f : scan.volumes[0].files) files.push_back(f);
    EXPECT_EQ(openDicom(files)->info().dims[2], 3);
}

TEST_F(Dicom, MixedOrientationsInOneSeriesAreSeparateVolumes) {
    TempDir dir;
    Series s;
    writeAxialSeries(dir.path(), s, {0.0, 1.0, 2.0});
    Slice coronal;
    coronal.iop = {1, 0, 0, 0, 0, -1};
    coronal.instance = 9;
    writeSlice(dir / "coronal.dcm", s, coronal, 0);
    const auto scan = scanDicom({dir.path().string()});
    ASSERT_EQ(scan.volumes.size(), 2u);
    EXPECT_THAT(errorOf([&] { openDicom({dir.path().string()}); }),
                HasSubstr("in one series (mixed orientations"));
    DicomOptions o;
    o.series = s.uid;
    const std::string err = errorOf([&] { openDicom({dir.path().string()}, o); });
    EXPECT_THAT(err, HasSubstr("mixed orientations"));
}

TEST_F(Dicom, ConvertReportsWhatItIgnoredAndInfoListsTheVolumes) {
    TempDir dir;
    Series a, b, palette;
    b.uid = "1.2.826.0.1.3680043.9.7777.2";
    b.seriesNumber = "4";
    b.modality = "MR";
    palette.uid = "1.2.826.0.1.3680043.9.7777.5";
    palette.photometric = "PALETTE COLOR";
    fs::create_directories(dir / "in" / "b");
    writeAxialSeries(dir / "in", a, {0.0, 1.0, 2.0});
    writeAxialSeries(dir / "in" / "b", b, {0.0, 1.5});
    std::ofstream(dir / "in" / "README.txt") << "not DICOM\n";
    writeStructuredReport(dir / "in" / "report.dcm");
    writeSlice(dir / "in" / "palette.dcm", palette, Slice{}, 0);
    const std::string in = q(dir / "in");

    const test::CommandResult info = test::volcastCommand("info " + in);
    ASSERT_EQ(info.exitCode, 0) << info.output;
    for (const std::string& want :
         {a.uid, b.uid, std::string("CT"), std::string("MR"), std::string("5x6x3"),
          std::string("5x6x2"), std::string("synthetic"), std::string("8 files: 2 volumes"),
          std::string("1 not DICOM"), std::string("1 without pixel data"),
          std::string("1 unsupported"), std::string("palette.dcm: palette colour image")})
        EXPECT_THAT(info.output, HasSubstr(want));

    // Two volumes: refused without --series, and nothing is written.
    const test::CommandResult none = test::volcastCommand("convert " + in + " -o " + q(dir / "x.volcast"));
    EXPECT_NE(none.exitCode, 0);
    EXPECT_THAT(none.output, HasSubstr("2 volumes found"));
    EXPECT_THAT(none.output, HasSubstr("--series"));
    EXPECT_FALSE(fs::exists(dir / "x.volcast"));

    // By UID, with a report of what the scan left out.
    const test::CommandResult byUid = test::volcastCommand(
        "convert " + in + " --series " + b.uid + " -o " + q(dir / "b.volcast"));
    ASSERT_EQ(byUid.exitCode, 0) << byUid.output;
    EXPECT_THAT(byUid.output,
                HasSubstr("8 files scanned; ignored 1 file not DICOM, 1 DICOM object without "
                          "pixel data (SR, RTSTRUCT, ...), 1 unsupported image ("));
    EXPECT_THAT(byUid.output, HasSubstr("palette.dcm: palette colour image"));
    EXPECT_THAT(byUid.output, HasSubstr("1 other volume ('volcast info' lists them)"));
    const store::StoreReader rb(dir / "b.volcast");
    EXPECT_EQ(rb.manifest().dims[2], 2);
    EXPECT_EQ(rb.manifest().metadata.at("seriesUid"), b.uid);
    // By index, as info numbers them (series number 3 first).
    EXPECT_EQ(convertCli(in + " --series 0", dir / "a.volcast").metadata.at("seriesUid"), a.uid);
}

TEST_F(Dicom, TheStoreKeepsTheSeriesFactsAndNoIdentifiers) {
    TempDir dir;
    fs::create_directories(dir / "in");
    Series s;
    writeAxialSeries(dir / "in", s, {0.0, 1.0, 2.0});
    const store::StoreManifest m = convertCli(q(dir / "in"), dir / "s.volcast");
    const std::map<std::string, std::string> expected{
        {"modality", "CT"},          {"manufacturer", "VOLCAST TEST"},
        {"seriesUid", s.uid},        {"seriesNumber", "3"},
        {"seriesDescription", "synthetic"}, {"windowCenter", "40"},
        {"windowWidth", "400"},      {"units", "HU"},
        {"orientation", "1\\0\\0\\0\\1\\0"}, {"frame", "LPS"},
        {"fileCount", "3"}};
    for (const auto& [key, value] : expected) {
        ASSERT_TRUE(m.metadata.count(key)) << key;
        EXPECT_EQ(m.metadata.at(key), value) << key;
    }
    EXPECT_EQ(m.modality, "CT");
    EXPECT_EQ(m.units, "HU");
    // No file of the store holds the patient's name or ID (both are in every slice).
    for (const auto& e : fs::recursive_directory_iterator(dir / "s.volcast")) {
        if (!e.is_regular_file()) continue;
        std::ifstream f(e.path(), std::ios::binary);
        const std::string bytes{std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>()};
        EXPECT_EQ(bytes.find("Secret"), std::string::npos) << e.path();
        EXPECT_EQ(bytes.find("ID-12345"), std::string::npos) << e.path();
    }
    // The digest follows the file list: the same slices under another name differ.
    const std::string digest = m.metadata.at("fileListDigest");
    EXPECT_EQ(digest.size(), 16u);
    EXPECT_EQ(convertCli(q(dir / "in"), dir / "again.volcast").metadata.at("fileListDigest"), digest);
    fs::rename(dir / "in" / "IM1.dcm", dir / "in" / "renamed.dcm");
    EXPECT_NE(convertCli(q(dir / "in"), dir / "renamed.volcast").metadata.at("fileListDigest"), digest);
}

TEST_F(Dicom, MemoryIsBoundedBySlabsNotSlices) {
#if defined(__SANITIZE_ADDRESS__)
    GTEST_SKIP() << "peak RSS is not meaningful under AddressSanitizer; the release and ci "
                    "presets run this test";
#endif
    // 480 slices of 256 x 256 (120 MiB as float, 240 MiB with the gradient magnitude)
    // against 16: the slab of 16^3 bricks and the decoder's look-ahead are a few MiB.
    TempDir dir;
    Series s;
    s.rows = s.columns = 256;
    s.rowSpacing = s.colSpacing = 1.0;
    std::vector<double> z(480);
    for (size_t k = 0; k < z.size(); ++k) z[k] = double(k);
    fs::create_directories(dir / "big");
    fs::create_directories(dir / "small");
    writeAxialSeries(dir / "big", s, z);
    writeAxialSeries(dir / "small", s, std::vector<double>(z.begin(), z.begin() + 16));
    auto peakMiB = [&](const fs::path& in, const fs::path& out) {
        return test::volcastPeakRssMiB({"convert", in.string(), "--brick-size", "16",
                                        "--chunk-bricks", "2,2,1", "-q", "-o", out.string()});
    };
    const double small = peakMiB(dir / "small", dir / "small.volcast");
    const double big = peakMiB(dir / "big", dir / "big.volcast");
    std::printf("peak RSS converting 480 DICOM slices of 256^2: %.1f MiB (16 slices: %.1f MiB)\n",
                big, small);
    EXPECT_LT(big - small, /*boundMiB=*/48.0);
}

TEST_F(Dicom, BadSliceStopsTheConversionUnlessSkipped) {
    TempDir dir;
    Series s;
    const std::vector<double> z{0.0, 1.0, 2.0, 3.0, 4.0};
    auto files = writeAxialSeries(dir.path(), s, z);
    // Truncate the last slice (z = 4, IM1.dcm) in its pixel data.
    fs::resize_file(files[4], fs::file_size(files[4]) - 10);
    std::string err = errorOf([&] { openDicom({dir.path().string()}); });
    EXPECT_THAT(err, HasSubstr("IM1.dcm"));
    EXPECT_THAT(err, HasSubstr("truncated"));
    EXPECT_EQ(scanDicom({dir.path().string()}).volumes.at(0).badFiles.size(), 1u);
    DicomOptions o;
    o.skipBadSlices = true;
    EXPECT_EQ(openDicom({dir.path().string()}, o)->info().dims[2], 4);
    // The CLI names the file it left out (a warning: even with -q).
    TempDir out;
    const test::CommandResult r = test::volcastCommand(
        "convert " + q(dir.path()) + " --skip-bad-slices -q -o " + q(out / "s.volcast"));
    EXPECT_EQ(r.exitCode, 0) << r.output;
    EXPECT_THAT(r.output, testing::ContainsRegex("warning: .*IM1\\.dcm.*truncated.*; skipped"));
    EXPECT_EQ(store::StoreReader(out / "s.volcast").manifest().dims[2], 4);

    // An interior bad slice leaves a gap: the missing-slice check still applies.
    TempDir interior;
    files = writeAxialSeries(interior.path(), s, z);
    fs::resize_file(files[2], fs::file_size(files[2]) - 10);
    err = errorOf([&] { openDicom({interior.path().string()}, o); });
    EXPECT_THAT(err, HasSubstr("missing slice"));

    // A file whose header cannot be read at all blocks every volume of the folder.
    TempDir other;
    writeAxialSeries(other.path(), s, {0.0, 1.0});
    std::ofstream(other / "junk.dcm") << "this is not DICOM";
    err = errorOf([&] { openDicom({other.path().string()}); });
    EXPECT_THAT(err, HasSubstr("junk.dcm"));
    EXPECT_EQ(openDicom({other.path().string()}, o)->info().dims[2], 2);
}

TEST_F(Dicom, FilesCutAnywhereGiveErrorsNotCrashes) {
    // GDCM asserts (aborts) when a file ends inside an element header; every cut must give an
    // Error naming the file instead.
    TempDir dir;
    Series s;
    const auto files = writeAxialSeries(dir.path(), s, {0.0});
    std::ifstream in(files[0], std::ios::binary);
    const std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    int errors = 0;
    for (size_t cut = 1; cut < bytes.size(); cut += 7) {
        const fs::path p = dir / "cut.dcm";
        std::ofstream(p, std::ios::binary).write(bytes.data(), std::streamsize(cut));
        const std::string err = errorOf([&] { readAll({p.string()}); });
        EXPECT_THAT(err, HasSubstr("cut.dcm")) << cut;
        errors += !err.empty();
    }
    EXPECT_GT(errors, 0);
}

TEST_F(Dicom, EmptyFolderAndMissingPath) {
    TempDir dir;
    std::ofstream(dir / "notes.txt") << "hello";
    const std::string err = errorOf([&] { openDicom({dir.path().string()}); });
    EXPECT_THAT(err, HasSubstr("no DICOM images"));
    try {
        openDicom({(dir / "absent").string()});
        FAIL() << "no error";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Io);
        EXPECT_THAT(e.message(), HasSubstr("absent"));
    }
}

TEST_F(Dicom, LooksLikeDicom) {
    TempDir dir;
    Series s;
    writeAxialSeries(dir.path(), s, {0.0});
    fs::copy_file(dir / "IM1.dcm", dir / "noextension");
    std::ofstream(dir / "volume.raw") << std::string(200, 'x');
    EXPECT_TRUE(looksLikeDicom(dir.path().string()));
    EXPECT_TRUE(looksLikeDicom((dir / "IM1.dcm").string()));
    EXPECT_TRUE(looksLikeDicom((dir / "noextension").string()));
    EXPECT_FALSE(looksLikeDicom((dir / "volume.raw").string()));
}

// --- real data -------------------------------------------------------------------------------

std::string data(const std::string& rel) {
    return (test::dataDir() / rel).string();
}

TEST_F(Dicom, AllTransferSyntaxesDecodeToIdenticalVoxels) {
    VOLCAST_REQUIRE_DATA("dicom_ts_variants_dcmqa");
    const auto reference = readAll({data("dicom_ts_variants_dcmqa/1.dcm")});
    ASSERT_EQ(reference.size(), size_t(64 * 64 * 35));  // a mosaic of 35 tiles (see below)
    EXPECT_EQ(*std::max_element(reference.begin(), reference.end()), 2362.0f);
    for (int n = 2; n <= 9; ++n) {
        const std::string f = data("dicom_ts_variants_dcmqa/" + std::to_string(n) + ".dcm");
        EXPECT_EQ(readAll({f}), reference) << f;
    }
}

TEST_F(Dicom, PydicomVariantsDecodeToIdenticalVoxels) {
    VOLCAST_REQUIRE_DATA("dicom_edgecases_pydicom");
    const std::string d = "dicom_edgecases_pydicom/debian_python3-pydicom/";
    const auto mr = readAll({data(d + "MR_small.dcm")});
    // pydicom's reference values: arr[0, 31:34], arr[-1, -3:]
    EXPECT_EQ(mr[31], 422.0f);
    EXPECT_EQ(mr[32], 319.0f);
    EXPECT_EQ(mr[33], 361.0f);
    EXPECT_EQ(mr[64 * 64 - 1], 862.0f);
    for (const char* v : {"MR_small_RLE.dcm", "MR_small_bigendian.dcm", "MR_small_expb.dcm",
                          "MR_small_implicit.dcm", "MR_small_jp2klossless.dcm",
                          "MR_small_jpeg_ls_lossless.dcm", "MR_small_padded.dcm"})
        EXPECT_EQ(readAll({data(d + v)}), mr) << v;

    const std::string e = "dicom_edgecases_pydicom/pydicom-data/";
    auto src = openDicom({data(e + "emri_small.dcm")});
    EXPECT_EQ(src->info().dims, (std::array<int64_t, 3>{64, 64, 10}));
    const auto emri = test::readAllPlanes(*src);
    const size_t frame = 64 * 64;
    EXPECT_EQ(emri[31], 206.0f);                     // frame 1 [0, 31]
    EXPECT_EQ(emri[4 * frame + 32], 82.0f);          // frame 5 [0, 32]
    EXPECT_EQ(emri[9 * frame + frame - 1], 147.0f);  // frame 10 [-1, -1]
    for (const char* v : {"emri_small_RLE.dcm", "emri_small_big_endian.dcm",
                          "emri_small_jpeg_2k_lossless.dcm", "emri_small_jpeg_ls_lossless.dcm"})
        EXPECT_EQ(readAll({data(e + v)}), emri) << v;

    // RT Dose, 32-bit multi-frame: stored * DoseGridScaling, same in all three encodings.
    const auto dose = readAll({data(d + "rtdose.dcm")});
    EXPECT_NEAR(dose[0], 1249000 * 1e-6, 1e-6);
    EXPECT_NEAR(dose[14 * 100 + 99], 799000 * 1e-6, 1e-6);
    EXPECT_EQ(readAll({data(d + "rtdose_expb.dcm")}), dose);
    EXPECT_EQ(readAll({data(d + "rtdose_rle.dcm")}), dose);
}

TEST_F(Dicom, SignedStreamsFollowTheHeader) {
    VOLCAST_REQUIRE_DATA("dicom_edgecases_pydicom");
    // JPEG-LS holds signed data as unsigned bit patterns: sign-extended from BitsStored 15
    // (pydicom's reference arr[59:65, 58]).
    const auto jls = readAll({data("dicom_edgecases_pydicom/pydicom-data/JLSL_16_15_1_1F.dcm")});
    const float expect[6] = {-2073, -2629, -1167, 5566, 11808, 15604};
    for (int r = 0; r < 6; ++r) EXPECT_EQ(jls[size_t((59 + r) * 128 + 58)], expect[r]) << r;
    // J2K stream unsigned, header signed 13-bit: read per the header (warning), as pydicom
    // does: -2000 .. 1896.
    const std::string mismatch =
        data("dicom_edgecases_pydicom/debian_python3-pydicom/J2K_pixelrep_mismatch.dcm");
    const auto j2k = readAll({mismatch});
    EXPECT_EQ(*std::min_element(j2k.begin(), j2k.end()), -2000.0f);
    EXPECT_EQ(*std::max_element(j2k.begin(), j2k.end()), 1896.0f);
    // ...and the conversion says so, naming the file (a warning: even with -q).
    TempDir dir;
    const test::CommandResult r =
        test::volcastCommand("convert " + q(mismatch) + " -q -o " + q(dir / "j.volcast"));
    EXPECT_EQ(r.exitCode, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("J2K_pixelrep_mismatch.dcm: pixel representation mismatch: "
                                    "the JPEG 2000 stream is unsigned but PixelRepresentation is 1"));
}

TEST_F(Dicom, TwelveBitMaskingAndSignExtension) {
    VOLCAST_REQUIRE_DATA("dicom_12bit_dcmqa");
    const auto plain = readAll({data("dicom_12bit_dcmqa/12bitUnsigned.dcm")});
    const auto junk = readAll({data("dicom_12bit_dcmqa/12bitUnsigned_0x0F0F.dcm")});
    const auto sgn = readAll({data("dicom_12bit_dcmqa/12bitSigned_0x0F0F.dcm")});
    ASSERT_EQ(plain.size(), junk.size());
    ASSERT_EQ(plain.size(), sgn.size());
    int64_t stripes = 0;
    for (size_t i = 0; i < plain.size(); ++i) {
        ASSERT_GE(junk[i], 0.0f);
        ASSERT_LE(junk[i], 4095.0f);  // the junk high bits are masked
        const bool stripe = junk[i] != plain[i];
        if (stripe) {
            ++stripes;
            ASSERT_TRUE(junk[i] == 3855.0f || junk[i] == 4095.0f) << i << " " << junk[i];
            ASSERT_EQ(sgn[i], junk[i] - 4096.0f);  // 0x0F0F -> -241, 0xFFFF -> -1
        } else {
            // Sign extension from bit 11: bit patterns >= 2048 are negative.
            ASSERT_EQ(sgn[i], plain[i] >= 2048 ? plain[i] - 4096 : plain[i]) << i;
        }
    }
    EXPECT_GT(stripes, 0);
}

TEST_F(Dicom, EveryBrokenFileGivesAClearError) {
    VOLCAST_REQUIRE_DATA("dicom_edgecases_pydicom");
    VOLCAST_REQUIRE_DATA("dicom_edgecases_nibabel");
    // The expected outcome of each problem file (a substring of the error).
    const std::map<std::string, std::string> expected{
        {"MR_truncated.dcm", "truncated"},
        {"badVR.dcm", "NumberOfFrames"},
        {"meta_missing_tsyntax.dcm", "not readable as DICOM"},
        {"no_meta.dcm", "not readable as DICOM"},
        {"ExplVR_BigEndNoMeta.dcm", "without PixelData"},
        {"csa_slice_norm.dcm", "no PixelData"},
        {"emri_small_jpeg_2k_lossless_too_short.dcm", "cannot decode"},
        // Its SIZ marker holds the delimiter's bytes: a width of 3722445056.
        {"JPEG2000-embedded-sequence-delimiter.dcm",
         "the JPEG 2000 stream is 3722445056 x 1024, the header says 256 x 1024"},
        {"SC_rgb_small_odd.dcm", "colour image"},
        {"ExplVR_BigEnd.dcm", "colour image"},
        {"liver_1frame.dcm", "SEG"},
        // nibabel's CSA test files: Siemens mosaics whose 48 images cannot tile 256 x 256
        // (7 x 7 tiles of 36.6 pixels): an inconsistent mosaic, not a 2D image.
        {"0.dcm", "does not divide into 7 x 7 tiles"},
        {"1.dcm", "does not divide into 7 x 7 tiles"},
    };
    int64_t files = 0;
    for (const char* folder : {"dicom_edgecases_pydicom", "dicom_edgecases_nibabel"}) {
        for (const auto& entry : fs::recursive_directory_iterator(test::dataDir() / folder)) {
            if (entry.path().extension() != ".dcm") continue;
            ++files;
            const std::string name = entry.path().filename().string();
            std::string err;
            try {
                auto src = openDicom({entry.path().string()});
                test::readAllPlanes(*src);
            } catch (const Error& e) {
                err = e.message();
                EXPECT_EQ(e.category(), ErrorCategory::Input) << err;
                EXPECT_THAT(err, HasSubstr(name));
            }
            if (auto it = expected.find(name); it != expected.end())
                EXPECT_THAT(err, HasSubstr(it->second)) << name;
            else
                EXPECT_EQ(err, "") << name;
        }
        // The folder as a whole: scanned, nothing thrown.
        const auto scan = scanDicom({(test::dataDir() / folder).string()});
        EXPECT_GT(scan.volumes.size(), 0u);
        EXPECT_GT(scan.nonImageObjects + int64_t(scan.broken.size()), 0);
    }
    EXPECT_GT(files, 40);
}

TEST_F(Dicom, BrokenInputThroughTheCliFailsAndWritesNothing) {
    VOLCAST_REQUIRE_DATA("dicom_edgecases_pydicom");
    VOLCAST_REQUIRE_DATA("dicom_edgecases_nibabel");
    std::map<std::string, fs::path> found;
    for (const char* folder : {"dicom_edgecases_pydicom", "dicom_edgecases_nibabel"})
        for (const auto& e : fs::recursive_directory_iterator(test::dataDir() / folder))
            found.emplace(e.path().filename().string(), e.path());
    TempDir dir;
    const fs::path out = dir / "out.volcast";
    for (const char* name :
         {"MR_truncated.dcm", "badVR.dcm", "meta_missing_tsyntax.dcm", "no_meta.dcm",
          "ExplVR_BigEndNoMeta.dcm", "emri_small_jpeg_2k_lossless_too_short.dcm",
          "JPEG2000-embedded-sequence-delimiter.dcm", "SC_rgb_small_odd.dcm", "liver_1frame.dcm",
          "0.dcm"}) {
        ASSERT_TRUE(found.count(name)) << name;
        const test::CommandResult r =
            test::volcastCommand("convert " + q(found.at(name)) + " -o " + q(out));
        EXPECT_NE(r.exitCode, 0) << name;
        EXPECT_THAT(r.output, HasSubstr("error")) << name;
        EXPECT_THAT(r.output, HasSubstr(name)) << r.output;
        EXPECT_TRUE(fs::is_empty(dir.path())) << name;  // no store, no temporary
    }
    // A folder without images.
    fs::create_directories(dir / "empty");
    std::ofstream(dir / "empty" / "notes.txt") << "no images here\n";
    const test::CommandResult r =
        test::volcastCommand("convert " + q(dir / "empty") + " -o " + q(out));
    EXPECT_NE(r.exitCode, 0);
    EXPECT_THAT(r.output, HasSubstr("no DICOM images found"));
    EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator()), 1);
}

TEST_F(Dicom, RealFilesDecodeToPydicomsRanges) {
    VOLCAST_REQUIRE_DATA("dicom_edgecases_pydicom");
    // pydicom's shape and stored minimum and maximum (FILES.tsv; its shape is frames, rows,
    // columns, ours columns x rows x slices), through each file's RescaleSlope/Intercept
    // (slope 1 in all): every transfer syntax and oddity the other tests only open.
    // 693_J2KI and 693_UNCI are one image, JPEG 2000 lossless and uncompressed.
    struct Case {
        const char* name;
        std::array<int64_t, 3> dims;
        double min, max;
    };
    const Case cases[] = {
        {"bad_sequence.dcm", {512, 512, 1}, 13 - 1024, 2267 - 1024},  // JPEG lossless
        {"image_dfl.dcm", {512, 512, 1}, 0, 255},  // deflated explicit little endian
        {"JPEG-lossy.dcm", {256, 1024, 1}, 0, 264},
        {"JPGExtended.dcm", {256, 1024, 1}, 0, 264},
        {"JPEG2000.dcm", {256, 1024, 1}, -30, 245},
        {"JPEG-LL.dcm", {256, 1024, 1}, 0, 278},
        {"CT_small.dcm", {128, 128, 1}, 128 - 1024, 2191 - 1024},
        {"693_J2KI.dcm", {512, 512, 1}, -2971 - 1024, 2836 - 1024},
        {"693_UNCI.dcm", {512, 512, 1}, -2971 - 1024, 2836 - 1024},
        {"explicit_VR-UN.dcm", {512, 512, 1}, -1024, 1186},  // rescale tags with VR UN
        {"eCT_Supplemental.dcm", {512, 512, 2}, 0 - 1024, 1196 - 1024},  // enhanced, 2 frames
    };
    std::map<std::string, fs::path> found;
    for (const auto& e : fs::recursive_directory_iterator(test::dataDir() / "dicom_edgecases_pydicom"))
        found.emplace(e.path().filename().string(), e.path());
    std::map<std::string, std::vector<float>> voxels;
    for (const Case& c : cases) {
        ASSERT_TRUE(found.count(c.name)) << c.name;
        auto src = openDicom({found.at(c.name).string()});
        EXPECT_EQ(src->info().dims, c.dims) << c.name;
        const auto v = test::readAllPlanes(*src);
        ASSERT_FALSE(v.empty()) << c.name;
        const auto [lo, hi] = std::minmax_element(v.begin(), v.end());
        EXPECT_EQ(*lo, float(c.min)) << c.name;
        EXPECT_EQ(*hi, float(c.max)) << c.name;
        voxels[c.name] = v;
    }
    EXPECT_EQ(voxels["693_J2KI.dcm"], voxels["693_UNCI.dcm"]);
}

TEST_F(Dicom, UndecodableSliceIsFilledWhenSkipped) {
    VOLCAST_REQUIRE_DATA("dicom_edgecases_pydicom");
    // The header is fine, the JPEG 2000 stream too short: found only while streaming.
    const std::string f =
        data("dicom_edgecases_pydicom/pydicom-data/emri_small_jpeg_2k_lossless_too_short.dcm");
    auto strict = openDicom({f});
    std::vector<float> plane(64 * 64);
    EXPECT_THAT(errorOf([&] { strict->readPlanes(1, plane.data()); }), HasSubstr("cannot decode"));
    DicomOptions o;
    o.skipBadSlices = true;
    const auto v = readAll({f}, o);
    ASSERT_EQ(v.size(), size_t(64 * 64 * 10));
    EXPECT_TRUE(std::all_of(v.begin(), v.end(), [](float x) { return x == 0.0f; }));
}

TEST_F(Dicom, CtPhantomGeometryAndHounsfieldUnits) {
    VOLCAST_REQUIRE_DATA("ct_atcm_phantom_ge");
    const std::string dir = data("ct_atcm_phantom_ge/dicom");
    const auto scan = scanDicom({dir});
    ASSERT_EQ(scan.volumes.size(), 1u);
    const auto& vol = scan.volumes[0];
    EXPECT_EQ(vol.dims, (std::array<int64_t, 3>{512, 512, 169}));
    EXPECT_TRUE(vol.problem.empty()) << vol.problem;
    // InstanceNumber runs opposite to z: instance 169 (z = -420) comes first.
    EXPECT_THAT(vol.files.front(), testing::EndsWith("_169.dcm"));
    EXPECT_THAT(vol.files.back(), testing::EndsWith("_1.dcm"));

    auto src = openDicom({dir});
    const VolumeInfo& info = src->info();
    EXPECT_EQ(info.dims, (std::array<int64_t, 3>{512, 512, 169}));
    EXPECT_NEAR(info.spacingMm[0], 0.976562, 1e-5);
    EXPECT_NEAR(info.spacingMm[1], 0.976562, 1e-5);
    EXPECT_NEAR(info.spacingMm[2], 5.0, 1e-6);  // from positions; the tag says 0.625
    EXPECT_NEAR(world(info, 0, 0, 0)[2], -420.0, 1e-6);
    EXPECT_NEAR(world(info, 0, 0, 168)[2], 420.0, 1e-6);
    EXPECT_EQ(info.dtype, DType::Int16);
    EXPECT_EQ(info.units, "HU");
    EXPECT_EQ(info.modality, "CT");
    ASSERT_TRUE(info.backgroundHint);
    EXPECT_EQ(*info.backgroundHint, -3024.0);  // PixelPaddingValue -2000, rescaled
    EXPECT_EQ(info.metadata.at("manufacturer"), "GE MEDICAL SYSTEMS");

    // The first plane against the stored values of its file (instance 169).
    gdcm::Reader r;
    r.SetFileName(vol.files.front().c_str());
    ASSERT_TRUE(r.Read());
    const auto& pd = r.GetFile().GetDataSet().GetDataElement(gdcm::Tag(0x7FE0, 0x0010));
    ASSERT_TRUE(pd.GetByteValue());
    std::vector<int16_t> storedValues(512 * 512);
    std::memcpy(storedValues.data(), pd.GetByteValue()->GetPointer(), storedValues.size() * 2);
    std::vector<float> plane(512 * 512);
    src->readPlanes(1, plane.data());
    int64_t padded = 0, tissue = 0;
    for (size_t i = 0; i < plane.size(); ++i) {
        if (storedValues[i] == -2000) {
            ++padded;
            ASSERT_EQ(plane[i], -3024.0f);
        } else {
            ++tissue;
            ASSERT_EQ(plane[i], float(storedValues[i] - 1024)) << i;
        }
    }
    EXPECT_GT(padded, 0);
    EXPECT_GT(tissue, 0);
    EXPECT_EQ(plane[256 * 512 + 256], float(storedValues[256 * 512 + 256] - 1024));
}

TEST_F(Dicom, ObliqueMrVoxelLandsOnItsSlicePosition) {
    VOLCAST_REQUIRE_DATA("mr_acr_phantom_siemens");
    const std::string dir = data("mr_acr_phantom_siemens/dicom");
    auto src = openDicom({dir});
    const VolumeInfo& info = src->info();
    EXPECT_EQ(info.dims, (std::array<int64_t, 3>{256, 256, 12}));
    EXPECT_NEAR(info.spacingMm[2], 10.0, 1e-3);
    EXPECT_EQ(info.dtype, DType::UInt16);
    // ImagePositionPatient of every file; the last slice is the one furthest along the normal.
    const auto scan = scanDicom({dir});
    ASSERT_EQ(scan.volumes.size(), 1u);
    ASSERT_EQ(scan.volumes[0].files.size(), 12u);
    for (size_t k = 0; k < 12; k += 11) {
        gdcm::Reader r;
        r.SetFileName(scan.volumes[0].files[k].c_str());
        ASSERT_TRUE(r.Read());
        const auto& de = r.GetFile().GetDataSet().GetDataElement(gdcm::Tag(0x0020, 0x0032));
        std::string ipp(de.GetByteValue()->GetPointer(), de.GetByteValue()->GetLength());
        std::replace(ipp.begin(), ipp.end(), '\\', ' ');
        std::istringstream in(ipp);
        Vec3 expect{};
        in >> expect[0] >> expect[1] >> expect[2];
        const Vec3 p = world(info, 0, 0, double(k));
        for (int c = 0; c < 3; ++c) EXPECT_NEAR(p[size_t(c)], expect[size_t(c)], 1e-3) << k;
    }
    EXPECT_NE(info.direction[2], 0.0);  // oblique: the slice axis is not z
}

TEST_F(Dicom, SiemensMosaicBecomesSlicesWithDcm2niixGeometry) {
    VOLCAST_REQUIRE_DATA("dicom_ts_variants_dcmqa");
    // A Siemens Trio EPI mosaic: 35 tiles of 64 x 64 in a 384 x 384 image (6 x 6, the last
    // tile empty), slices 3.6 mm apart (SpacingBetweenSlices) along the CSA SliceNormalVector.
    const std::string file = data("dicom_ts_variants_dcmqa/1.dcm");
    auto src = openDicom({file});
    const VolumeInfo& info = src->info();
    EXPECT_EQ(info.dims, (std::array<int64_t, 3>{64, 64, 35}));
    EXPECT_NEAR(info.spacingMm[0], 3.25, 1e-9);
    EXPECT_NEAR(info.spacingMm[2], 3.6, 1e-6);
    // dcm2niix 1.0.20220720 on this file: sform (RAS) origin (104, -58.684311, -84.798035) for
    // its voxel (0, 0, 0), which is our (0, 63, 0) (it flips the rows); in LPS:
    const Vec3 p = world(info, 0, 63, 0);
    const Vec3 expect{-104.0, 58.684311, -84.798035};
    for (int c = 0; c < 3; ++c) EXPECT_NEAR(p[size_t(c)], expect[size_t(c)], 1e-3) << c;
    // ... and its slice axis (0, -0.388798, 3.578943) RAS per voxel.
    const Vec3 p1 = world(info, 0, 63, 1);
    EXPECT_NEAR(p1[1] - p[1], 0.388798, 1e-5);
    EXPECT_NEAR(p1[2] - p[2], 3.578943, 1e-5);
    // Tile k holds the stored mosaic's block (k % 6, k / 6), voxel for voxel.
    gdcm::ImageReader reader;
    reader.SetFileName(file.c_str());
    ASSERT_TRUE(reader.Read());
    std::vector<uint16_t> mosaic(384 * 384);
    ASSERT_EQ(reader.GetImage().GetBufferLength(), mosaic.size() * 2);
    ASSERT_TRUE(reader.GetImage().GetBuffer(reinterpret_cast<char*>(mosaic.data())));
    const auto volume = test::readAllPlanes(*src);
    for (int64_t k = 0; k < 35; k += 17)
        for (int64_t y = 0; y < 64; y += 7)
            for (int64_t x = 0; x < 64; x += 5) {
                const size_t stored = size_t((k / 6 * 64 + y) * 384 + (k % 6) * 64 + x);
                ASSERT_EQ(volume[size_t((k * 64 + y) * 64 + x)], float(mosaic[stored] & 0x0FFF))
                    << k << " " << x << " " << y;
            }
}

TEST_F(Dicom, CsaHeaderReaderNeverReadsPastItsBytes) {
    VOLCAST_REQUIRE_DATA("dicom_ts_variants_dcmqa");
    gdcm::Reader reader;
    reader.SetFileName(data("dicom_ts_variants_dcmqa/1.dcm").c_str());
    ASSERT_TRUE(reader.Read());
    const gdcm::PrivateTag tag(0x0029, 0x0010, "SIEMENS CSA HEADER");
    const gdcm::ByteValue* bv = reader.GetFile().GetDataSet().GetDataElement(tag).GetByteValue();
    ASSERT_NE(bv, nullptr);
    const std::string csa(bv->GetPointer(), bv->GetLength());
    const auto whole = dicomdetail::readCsaHeader(csa.data(), csa.size());
    ASSERT_TRUE(whole.has_value());
    EXPECT_EQ(whole->at("NumberOfImagesInMosaic"), std::vector<std::string>{"35"});
    EXPECT_EQ(whole->at("SliceNormalVector").size(), 3u);
    // Every truncation is refused; damaged bytes give a header or nothing, and (in the ASan
    // build) never a read outside them: each case is copied to a buffer of its exact size.
    for (size_t n = 0; n < csa.size(); n += 7) {
        const std::vector<char> cut(csa.begin(), csa.begin() + long(n));
        EXPECT_FALSE(dicomdetail::readCsaHeader(cut.data(), cut.size()).has_value()) << n;
    }
    std::mt19937 rng(2026);
    for (int i = 0; i < 3000; ++i) {
        std::string bytes = csa;
        for (int d = 0; d < 1 + i % 3; ++d)
            if (!bytes.empty()) test::damage(bytes, rng, bytes.size());
        const std::vector<char> exact(bytes.begin(), bytes.end());
        (void)dicomdetail::readCsaHeader(exact.data(), exact.size());
    }
}

/// What `volcast info FILE` prints in a child process, which must succeed with a peak RSS
/// under 256 MiB: a damaged size is refused before anything is allocated for it.
std::string infoWithinMemory(const fs::path& file) {
    const fs::path out = file.string() + ".txt";
    const ChildRun r = runMeasured(VOLCAST_BINARY, {"info", file.string()}, out);
    const std::string text = test::fileBytes(out);
    EXPECT_TRUE(r.succeeded()) << file << ": " << text;
    EXPECT_LT(r.peakRssBytes, int64_t(256) << 20) << file;
    EXPECT_LT(r.wallSeconds, 10.0) << file;
    return text;
}

/// Where the data set of a DICOM file's @p bytes begins: after the preamble, "DICM" and the meta
/// group, whose length (0002,0000) UL is its first element.
size_t dataSetStart(const std::string& bytes) {
    uint32_t group = 0;
    std::memcpy(&group, bytes.data() + 140, 4);
    return 144 + size_t(group);
}

/// Overwrites the 4-byte length of the first element or item @p tag (its 4 bytes as stored) of
/// @p bytes, found after byte @p from, with @p length; @p at is the length's offset from the tag.
void setLength(std::string& bytes, const std::string& tag, size_t at, uint32_t length,
               bool bigEndian, size_t from = 0) {
    const size_t pos = bytes.find(tag, from);
    ASSERT_NE(pos, std::string::npos);
    for (int i = 0; i < 4; ++i)
        bytes[pos + at + size_t(i)] = char(length >> (8 * (bigEndian ? 3 - i : i)) & 0xFF);
}

TEST_F(Dicom, DamagedLengthsAreRefusedBeforeGdcmAllocatesThem) {
    VOLCAST_REQUIRE_DATA("dicom_ts_variants_dcmqa");
    // GDCM allocates and clears what a length declares before it reads the value: a 3.75 GiB
    // length of the Siemens CSA header took 28 s and 3.8 GiB through `volcast info`. The
    // lengths are checked first: each copy is a clear error, in little time and memory.
    test::TempDir dir;
    const std::string csaLe("\x29\x00\x10\x10", 4), csaBe("\x00\x29\x10\x10", 4);
    const std::string item("\xFE\xFF\x00\xE0", 4);
    struct Case {
        const char* file;
        std::function<void(std::string&)> damage;
        const char* expected;
    };
    const uint32_t huge = 0xF0000000;
    const std::vector<Case> cases = {
        {"1.dcm", [&](std::string& b) { setLength(b, csaLe, 8, huge, false); },
         "element (0029,1010)"},
        {"2.dcm", [&](std::string& b) { setLength(b, csaLe, 4, huge, false); },
         "element (0029,1010)"},
        {"3.dcm", [&](std::string& b) { setLength(b, csaBe, 8, huge, true); },
         "element (0029,1010)"},
        // No VR where one belongs: GDCM then reads the element as implicit VR, its length
        // from the VR's bytes on (found by libFuzzer).
        {"1.dcm",
         [&](std::string& b) { setLength(b, std::string("\x08\x00\x70\x00", 4), 4, huge, false); },
         "element (0008,0070)"},
        // The first fragment of JPEG-LS pixel data (after the basic offset table).
        {"7.dcm",
         [&](std::string& b) {
             const size_t table = b.find(item, b.find(std::string("\xE0\x7F\x10\x00", 4)));
             setLength(b, item, 4, huge, false, table + 8);
         },
         "item (FFFE,E000)"},
        // Letters that are no VR ("LO" damaged to "MO"): GDCM reads a 4-byte length after
        // two reserved bytes, from the value's first bytes (found by libFuzzer).
        {"1.dcm",
         [&](std::string& b) {
             const std::string manufacturer("\x08\x00\x70\x00LO", 6);
             b[b.find(manufacturer) + 4] = 'M';
             setLength(b, std::string("\x08\x00\x70\x00MO", 6), 8, huge, false);
         },
         "element (0008,0070)"},
        // The fragments' delimiter zeroed and an element after it: GDCM's whole-file read
        // takes the elements after damaged fragments as elements (found by libFuzzer).
        {"7.dcm",
         [&](std::string& b) {
             const size_t end = b.rfind(std::string("\xFE\xFF\xDD\xE0", 4));
             ASSERT_NE(end, std::string::npos);
             std::fill(b.begin() + long(end), b.begin() + long(end) + 8, '\0');
             b += std::string("\x00\x00\x03\xFF\x00\x00\x00\xF0", 8);
         },
         "element (0000,FF03)"},
        // The meta group without the preamble before it (found by libFuzzer).
        {"1.dcm",
         [&](std::string& b) {
             b = b.substr(132);
             setLength(b, csaLe, 8, huge, false);
         },
         "element (0029,1010)"},
        // A bare data set (no preamble, no meta group): GDCM guesses its syntax and reads on.
        {"2.dcm",
         [&](std::string& b) {
             b = b.substr(dataSetStart(b));
             setLength(b, csaLe, 4, huge, false);
         },
         "element (0029,1010)"},
    };
    for (const Case& c : cases) {
        std::string bytes = test::fileBytes(data(str("dicom_ts_variants_dcmqa/", c.file)));
        c.damage(bytes);
        const fs::path copy = dir / c.file;
        test::writeBytes(copy, bytes);
        const std::string text = infoWithinMemory(copy);
        EXPECT_THAT(text, HasSubstr(str("damaged: ", c.expected))) << c.file;
        EXPECT_THAT(text, HasSubstr("declares 4026531840 bytes")) << c.file;
    }
}

/// Raw deflate (PS3.5 A.5) of @p bytes, or its inverse.
std::string rawDeflate(const std::string& bytes, bool inflating) {
    z_stream z{};
    EXPECT_EQ(inflating ? inflateInit2(&z, -15)
                        : deflateInit2(&z, 6, Z_DEFLATED, -15, 8, Z_DEFAULT_STRATEGY),
              Z_OK);
    std::string out;
    z.next_in = reinterpret_cast<Bytef*>(const_cast<char*>(bytes.data()));
    z.avail_in = uInt(bytes.size());
    int r = Z_OK;
    while (r == Z_OK) {
        char chunk[65536];
        z.next_out = reinterpret_cast<Bytef*>(chunk);
        z.avail_out = sizeof chunk;
        r = inflating ? inflate(&z, Z_NO_FLUSH) : deflate(&z, Z_FINISH);
        out.append(chunk, sizeof chunk - z.avail_out);
    }
    EXPECT_EQ(r, Z_STREAM_END);
    inflating ? inflateEnd(&z) : deflateEnd(&z);
    return out;
}

TEST_F(Dicom, ADamagedLengthInADeflatedDataSetIsRefusedBeforeGdcmInflatesIt) {
    VOLCAST_REQUIRE_DATA("dicom_edgecases_pydicom/debian_python3-pydicom/image_dfl.dcm");
    // The data set is deflated, so its lengths are only visible inflated: GDCM inflated the
    // whole file and allocated what a damaged length said (1.9 GB for a 4.6 KB file).
    test::TempDir dir;
    std::string bytes =
        test::fileBytes(data("dicom_edgecases_pydicom/debian_python3-pydicom/image_dfl.dcm"));
    const size_t start = dataSetStart(bytes);
    std::string inflated = rawDeflate(bytes.substr(start), true);
    setLength(inflated, std::string("\xE0\x7F\x10\x00", 4), 8, 0xF0000000, false);
    test::writeBytes(dir / "dfl.dcm", bytes.substr(0, start) + rawDeflate(inflated, false));
    const std::string text = infoWithinMemory(dir / "dfl.dcm");
    EXPECT_THAT(text, HasSubstr("damaged: element (7FE0,0010) at byte"));
    EXPECT_THAT(text, HasSubstr("of the inflated data set declares 4026531840 bytes"));
}

TEST_F(Dicom, AFrameCountTheFileCannotHoldIsRefusedBeforeItIsAllocated) {
    // A NumberOfFrames of 2^24 in a file of a few hundred bytes: per-frame tables of that size
    // would take gigabytes before the pixel data's length was ever compared.
    test::TempDir dir;
    Series s;
    gdcm::DataSet ds = baseDataSet(s, int64_t(1) << 24, 1);
    putPixels(ds, slicePixels(s, 0));
    writeDataSet(dir / "frames.dcm", ds);
    const std::string text = infoWithinMemory(dir / "frames.dcm");
    EXPECT_THAT(text, HasSubstr("x 16777216 voxels of 16 bits need"));
    EXPECT_THAT(text, HasSubstr("but the file holds"));
}

/// An RLE frame of @p segments segments of @p bytes bytes each: literal runs of up to 128.
std::string rleFrame(uint32_t segments, size_t bytes) {
    std::string body;
    std::vector<uint32_t> offsets;
    for (uint32_t s = 0; s < segments; ++s) {
        offsets.push_back(uint32_t(64 + body.size()));
        for (size_t done = 0; done < bytes;) {
            const size_t run = std::min<size_t>(128, bytes - done);
            body += char(run - 1);
            for (size_t i = 0; i < run; ++i) body += char((done + i) * (s + 3));
            done += run;
        }
    }
    std::string frame(64, '\0');
    std::memcpy(frame.data(), &segments, 4);
    std::memcpy(frame.data() + 4, offsets.data(), 4 * offsets.size());
    return frame + body;
}

std::optional<std::string> rleProblem(const std::string& frame, uint32_t segments, size_t bytes) {
    return dicomdetail::rleFrameProblem(reinterpret_cast<const uint8_t*>(frame.data()),
                                        frame.size(), {segments, bytes});
}

TEST(DicomRle, OnlyFramesThatDecodeToExactlyTheirPixelsPass) {
    const std::string good = rleFrame(2, 300);
    EXPECT_EQ(rleProblem(good, 2, 300), std::nullopt);
    // A replicate run (-127: 128 copies) and a no-operation byte (-128) decode as well.
    std::string replicate = rleFrame(1, 0);
    replicate += std::string("\x81\x07\x80\x00\x05", 5);
    EXPECT_EQ(rleProblem(replicate, 1, 129), std::nullopt);

    auto withCount = [&](uint32_t n) {
        std::string f = good;
        std::memcpy(f.data(), &n, 4);
        return f;
    };
    // GDCM divides by the count and indexes its 15 offsets with it.
    EXPECT_THAT(rleProblem(withCount(0), 2, 300).value_or(""), HasSubstr("has 0 segments, 2"));
    EXPECT_THAT(rleProblem(withCount(16), 2, 300).value_or(""), HasSubstr("has 16 segments"));
    EXPECT_THAT(rleProblem(withCount(0xFFFFFFFF), 2, 300).value_or(""),
                HasSubstr("has 4294967295 segments"));
    EXPECT_THAT(rleProblem(good, 1, 300).value_or(""), HasSubstr("has 2 segments, 1 expected"));
    EXPECT_THAT(rleProblem(good.substr(0, 40), 2, 300).value_or(""),
                HasSubstr("has no 64-byte header"));

    std::string offset = good;
    const uint32_t past = uint32_t(good.size());
    std::memcpy(offset.data() + 8, &past, 4);
    EXPECT_THAT(rleProblem(offset, 2, 300).value_or(""),
                HasSubstr(str("segment 2 starts at byte ", past)));
    std::string first = good;
    first[4] = 65;
    EXPECT_THAT(rleProblem(first, 2, 300).value_or(""), HasSubstr("segment 1 starts at byte 65"));
    // Cut short: the last run's bytes are missing, then the run byte itself.
    EXPECT_THAT(rleProblem(good.substr(0, good.size() - 1), 2, 300).value_or(""),
                HasSubstr("segment 2 has a run past the end"));
    EXPECT_THAT(rleProblem(good.substr(0, good.size() - 45), 2, 300).value_or(""),
                HasSubstr("segment 2 ends after 256 of 300 bytes"));
    // More bytes than the pixels: GDCM would copy them past its buffer's end.
    EXPECT_THAT(rleProblem(good, 2, 299).value_or(""),
                HasSubstr("segment 1 decodes to 300 bytes, not 299"));
}

/// Offset in @p bytes of frame @p frame's fragment value (its RLE header), after the pixel
/// data element and the basic offset table.
size_t rleFrameAt(const std::string& bytes, int frame) {
    const std::string item("\xFE\xFF\x00\xE0", 4);
    size_t pos = bytes.find(item, bytes.rfind(std::string("\xE0\x7F\x10\x00", 4)));
    for (int i = 0; i < frame; ++i) {
        uint32_t length = 0;
        std::memcpy(&length, bytes.data() + pos + 4, 4);
        pos += 8 + length;
    }
    return pos + 8;
}

TEST_F(Dicom, DamagedRleFramesAreRefusedBeforeGdcmDecodesThem) {
    const std::string mr = "dicom_edgecases_pydicom/debian_python3-pydicom/MR_small_RLE.dcm";
    const std::string dose = "dicom_edgecases_pydicom/debian_python3-pydicom/rtdose_rle.dcm";
    VOLCAST_REQUIRE_DATA(mr);
    VOLCAST_REQUIRE_DATA(dose);
    test::TempDir dir;
    auto put32 = [](std::string& b, size_t at, uint32_t v) { std::memcpy(b.data() + at, &v, 4); };
    struct Case {
        std::string file;
        std::function<void(std::string&)> damage;
        const char* expected;
    };
    const std::vector<Case> cases = {
        // A segment count of 0 made GDCM divide by zero (SIGFPE).
        {mr, [&](std::string& b) { put32(b, rleFrameAt(b, 1), 0); }, "has 0 segments, 2"},
        {mr, [&](std::string& b) { put32(b, rleFrameAt(b, 1), 0xFFFFFFFF); },
         "has 4294967295 segments, 2"},
        {mr, [&](std::string& b) { put32(b, rleFrameAt(b, 1) + 8, 0x7FFFFFF0); },
         "RLE segment 2 starts at byte 2147483632"},
        // libFuzzer: the fourth segment of frame 2 of 15 moved to the fragment's last bytes;
        // GDCM's RLE decoder then read outside its buffers (ASan: SEGV).
        {dose,
         [&](std::string& b) {
             const size_t at = rleFrameAt(b, 2);
             uint32_t length = 0;
             std::memcpy(&length, b.data() + at - 4, 4);
             put32(b, at + 16, length - 2);
         },
         "frame 2: RLE segment 4 "},
    };
    int i = 0;
    for (const Case& c : cases) {
        std::string bytes = test::fileBytes(data(c.file));
        c.damage(bytes);
        const fs::path copy = dir / str("rle-", i++, ".dcm");
        test::writeBytes(copy, bytes);
        const std::string err = errorOf([&] {
            auto src = openDicom({copy.string()});
            test::readAllPlanes(*src);
        });
        EXPECT_THAT(err, HasSubstr(copy.string())) << c.expected;
        EXPECT_THAT(err, HasSubstr(c.expected));
    }
    // The undamaged files decode as before.
    for (const std::string& f : {mr, dose})
        EXPECT_NO_THROW(test::readAllPlanes(*openDicom({data(f)})));
}

/// A JPEG 2000 codestream start: SOC and a SIZ marker for @p columns x @p rows, @p components
/// components of @p bits bits, subsampled by @p sub.
std::string j2kStart(uint32_t columns, uint32_t rows, int components, int bits, int sub = 1) {
    std::string b("\xFF\x4F\xFF\x51", 4);
    auto be16 = [&](uint32_t v) { b += char(v >> 8), b += char(v & 0xFF); };
    auto be32 = [&](uint32_t v) { be16(v >> 16), be16(v & 0xFFFF); };
    be16(uint32_t(38 + 3 * components));          // Lsiz
    be16(0);                                      // Rsiz
    be32(columns), be32(rows), be32(0), be32(0);  // Xsiz Ysiz XOsiz YOsiz
    be32(columns), be32(rows), be32(0), be32(0);  // tiles
    be16(uint32_t(components));
    for (int c = 0; c < components; ++c) b += char(bits - 1), b += char(sub), b += char(sub);
    return b + std::string("\xFF\x52\x00\x0C", 4);  // COD follows
}

/// A JPEG (or, with @p ls, JPEG-LS) stream start: SOI, a DQT segment, then the frame header.
std::string jpegStart(uint32_t columns, uint32_t rows, int components, int bits, bool ls) {
    std::string b("\xFF\xD8\xFF\xDB\x00\x04\x00\x00", 8);
    b += ls ? std::string("\xFF\xF7", 2) : std::string("\xFF\xC3", 2);
    const uint32_t length = 8 + 3 * uint32_t(components);
    b += char(length >> 8), b += char(length & 0xFF), b += char(bits);
    b += char(rows >> 8), b += char(rows & 0xFF), b += char(columns >> 8),
        b += char(columns & 0xFF);
    b += char(components);
    for (int c = 0; c < components; ++c) b += std::string("\x01\x11\x00", 3);
    return b + std::string("\xFF\xDA", 2);
}

std::optional<std::string> streamProblem(const std::string& b, const char* uid) {
    return dicomdetail::codestreamProblem(reinterpret_cast<const uint8_t*>(b.data()), b.size(), uid,
                                          {64, 48, 1, 16});
}

TEST(DicomCodestream, FramesThatDeclareAnotherImageThanTheHeaderAreRefused) {
    const char* j2k = "1.2.840.10008.1.2.4.90";
    const char* jpeg = "1.2.840.10008.1.2.4.70";
    const char* jls = "1.2.840.10008.1.2.4.80";
    EXPECT_EQ(streamProblem(j2kStart(64, 48, 1, 12), j2k), std::nullopt);
    EXPECT_EQ(streamProblem(jpegStart(64, 48, 1, 16, false), jpeg), std::nullopt);
    EXPECT_EQ(streamProblem(jpegStart(64, 48, 1, 12, true), jls), std::nullopt);
    // A later fragment of a frame starts no codestream: nothing to judge.
    EXPECT_EQ(streamProblem(std::string(100, '\x11'), j2k), std::nullopt);
    // What GDCM would write past its buffer: more rows, columns, components or bits.
    EXPECT_THAT(streamProblem(j2kStart(64, 4160, 1, 12), j2k).value_or(""),
                HasSubstr("the JPEG 2000 stream is 64 x 4160, the header says 64 x 48"));
    EXPECT_THAT(streamProblem(j2kStart(64, 48, 3, 8), j2k).value_or(""),
                HasSubstr("has 3 components, the header 1"));
    EXPECT_THAT(streamProblem(j2kStart(64, 48, 1, 24), j2k).value_or(""),
                HasSubstr("24-bit samples, more than BitsAllocated 16"));
    EXPECT_THAT(streamProblem(j2kStart(64, 48, 1, 12, 2), j2k).value_or(""),
                HasSubstr("subsamples component 0"));
    EXPECT_THAT(streamProblem(j2kStart(64, 48, 1, 12).substr(0, 30), j2k).value_or(""),
                HasSubstr("no SIZ marker"));
    EXPECT_THAT(streamProblem(jpegStart(640, 48, 1, 16, false), jpeg).value_or(""),
                HasSubstr("the JPEG stream is 640 x 48"));
    EXPECT_THAT(streamProblem(jpegStart(64, 48, 3, 8, false), jpeg).value_or(""),
                HasSubstr("3 components"));
    EXPECT_THAT(streamProblem(jpegStart(64, 480, 1, 12, true), jls).value_or(""),
                HasSubstr("the JPEG-LS stream is 64 x 480"));
    EXPECT_THAT(streamProblem(std::string("\xFF\xD8\xFF\xDA\x00\x02", 6), jpeg).value_or(""),
                HasSubstr("no frame header before its scan"));
    EXPECT_THAT(streamProblem(jpegStart(64, 48, 1, 16, false).substr(0, 14), jpeg).value_or(""),
                HasSubstr("cut short"));
}

TEST_F(Dicom, ACodestreamLargerThanTheHeaderIsRefusedBeforeGdcmDecodesIt) {
    const std::string file = "dicom_edgecases_pydicom/pydicom-data/emri_small_jpeg_2k_lossless.dcm";
    VOLCAST_REQUIRE_DATA(file);
    // libFuzzer: frame 2 of this 64 x 64 x 10 file declared 64 x 4160 pixels, and GDCM's
    // region reader wrote them past its 8 KiB frame buffer (ASan: SEGV on a write in
    // JPEG2000Codec::DecodeByStreamsCommon; without ASan glibc later aborted in free()).
    test::TempDir dir;
    std::string bytes = test::fileBytes(data(file));
    const std::string siz("\xFF\x4F\xFF\x51", 4);
    size_t at = bytes.find(siz);
    at = bytes.find(siz, at + 1);  // frame 2
    ASSERT_NE(at, std::string::npos);
    // Ysiz: after SOC SIZ (4), Lsiz and Rsiz (4) and Xsiz (4).
    const std::string ysiz("\x00\x00\x10\x40", 4);
    bytes.replace(at + 12, 4, ysiz);
    test::writeBytes(dir / "tall.dcm", bytes);
    const std::string err =
        errorOf([&] { test::readAllPlanes(*openDicom({(dir / "tall.dcm").string()})); });
    EXPECT_THAT(err, HasSubstr("tall.dcm"));
    EXPECT_THAT(err, HasSubstr("pixel data fragment 2: the JPEG 2000 stream is 64 x 4160, the "
                               "header says 64 x 64"));
    EXPECT_NO_THROW(test::readAllPlanes(*openDicom({data(file)})));
}

TEST_F(Dicom, ASingleFileWithoutPreambleIsReadAsDicomByItsContent) {
    const std::string ct = "dicom_edgecases_pydicom/debian_python3-pydicom/CT_small.dcm";
    const std::string implicitVr = "dicom_ts_variants_dcmqa/1.dcm";
    VOLCAST_REQUIRE_DATA(ct);
    VOLCAST_REQUIRE_DATA(implicitVr);
    // ACR-NEMA style: the data set alone, without preamble or meta group, under a name that is
    // no DICOM extension (VTK's mr.001 was read as headerless raw: "dims unknown").
    test::TempDir dir;
    for (const std::string& f : {ct, implicitVr}) {
        SCOPED_TRACE(f);
        const std::string bytes = test::fileBytes(data(f));
        const fs::path bare = dir / "scan.001";
        test::writeBytes(bare, bytes.substr(dataSetStart(bytes)));
        EXPECT_TRUE(startsWithDataSetElements(bare.string()));
        auto source = openInput({bare.string()}, {});
        EXPECT_EQ(source->info().format, "dicom");
        EXPECT_EQ(test::readAllPlanes(*source), readAll({data(f)}));
    }
    // Raw data that happens to start with 08 00 stays raw.
    std::vector<uint16_t> values(4 * 4 * 4);
    for (size_t i = 0; i < values.size(); ++i) values[i] = uint16_t(8 + 1000 * i);
    const fs::path raw = dir / "v_4x4x4_uint16.raw";
    test::writeBytes(raw,
                     std::string(reinterpret_cast<const char*>(values.data()), values.size() * 2));
    EXPECT_FALSE(startsWithDataSetElements(raw.string()));
    EXPECT_EQ(openInput({raw.string()}, {})->info().format, "raw");
}

TEST_F(Dicom, DamagedSiemensFilesNeverAbort) {
    VOLCAST_REQUIRE_DATA("dicom_ts_variants_dcmqa");
    // Real Siemens MR files (implicit VR, RLE, JPEG-LS, JPEG 2000, ...) with byte-level damage
    // in their first 16 KiB, where the CSA header lies: each converts or is a clear error. An
    // abort (GDCM's assertions on a damaged CSA header) would end this test's process.
    test::TempDir dir;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(test::dataDir() / "dicom_ts_variants_dcmqa"))
        if (e.path().extension() == ".dcm") files.push_back(e.path());
    std::sort(files.begin(), files.end());
    ASSERT_FALSE(files.empty());
    std::mt19937 rng(7);
    int errors = 0, converted = 0;
    const int copies = 90;  // 10 per file; of 240 such copies, 42 aborted through GDCM's CSA reader
    for (int i = 0; i < copies; ++i) {
        std::string bytes = test::fileBytes(files[size_t(i) % files.size()]);
        test::damage(bytes, rng, 16384);
        const fs::path copy = dir / str("damaged-", i, ".dcm");
        std::ofstream(copy, std::ios::binary) << bytes;
        try {
            auto src = openDicom({copy.string()});
            test::readAllPlanes(*src);
            ++converted;
        } catch (const Error& e) {
            EXPECT_FALSE(e.message().empty());
            ++errors;
        }
    }
    EXPECT_EQ(errors + converted, copies);
    EXPECT_GT(errors, 0);  // the damage is real
}

}  // namespace
}  // namespace volcast
