// NIfTI input: fixtures written with nifticlib (every scalar type, both byte orders, scaled,
// oblique, 4D, .nii.gz and .hdr/.img) read back exactly, damaged headers as clear errors, and
// dcm2niix's NIfTI of real series against volcast's own reading of the DICOM files.
#include "converters/OpenInput.h"
#include "converters/raw/RawReader.h"
#include "core/Error.h"

#include "TestSupport.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nifti2_io.h>

#include <cmath>
#include <cstring>
#include <fstream>

namespace volcast {
namespace {

namespace fs = std::filesystem;
using testing::HasSubstr;

using test::errorOf;

/// A fixture: dims 5 x 4 x 3 (x @p volumes), value(i, j, k, t) = stored(i + 5 j + 20 k + 60 t).
struct Fixture {
    int datatype = DT_INT16;
    int64_t volumes = 1;
    double slope = 0, intercept = 0;  // scl_slope 0: unscaled
    bool oblique = false;
    int units = NIFTI_UNITS_MM;
};

double stored(int64_t n, int datatype) {
    // Negative values for the signed types, fractions for the float ones.
    const bool isSigned = datatype == DT_INT8 || datatype == DT_INT16 || datatype == DT_INT32 ||
                          datatype == DT_FLOAT32 || datatype == DT_FLOAT64;
    const double v = double(n % 97) - (isSigned ? 40.0 : 0.0);
    return datatype == DT_FLOAT32 || datatype == DT_FLOAT64 ? v + 0.25 : v;
}

/// The sform of the fixtures (RAS, mm): an oblique one rotates by 30 degrees about z.
nifti_dmat44 fixtureSform(bool oblique) {
    nifti_dmat44 m{};
    const double c = oblique ? std::cos(M_PI / 6) : 1.0, s = oblique ? std::sin(M_PI / 6) : 0.0;
    const double spacing[3] = {0.5, 0.75, 2.0};
    m.m[0][0] = c * spacing[0];
    m.m[0][1] = -s * spacing[1];
    m.m[1][0] = s * spacing[0];
    m.m[1][1] = c * spacing[1];
    m.m[2][2] = spacing[2];
    m.m[0][3] = 10;
    m.m[1][3] = -20;
    m.m[2][3] = 30;
    m.m[3][3] = 1;
    return m;
}

void writeFixture(const fs::path& path, const Fixture& f) {
    const int64_t dims[8] = {f.volumes > 1 ? 4 : 3, 5, 4, 3, f.volumes, 1, 1, 1};
    nifti_image* nim = nifti_make_new_nim(dims, f.datatype, 1);
    ASSERT_NE(nim, nullptr);
    for (int64_t n = 0; n < nim->nvox; ++n) {
        const double v = stored(n, f.datatype);
        char* p = static_cast<char*>(nim->data) + n * nim->nbyper;
        switch (f.datatype) {
            case DT_UINT8:
                *reinterpret_cast<uint8_t*>(p) = uint8_t(v);
                break;
            case DT_INT8:
                *reinterpret_cast<int8_t*>(p) = int8_t(v);
                break;
            case DT_UINT16:
                *reinterpret_cast<uint16_t*>(p) = uint16_t(v);
                break;
            case DT_INT16:
                *reinterpret_cast<int16_t*>(p) = int16_t(v);
                break;
            case DT_UINT32:
                *reinterpret_cast<uint32_t*>(p) = uint32_t(v);
                break;
            case DT_INT32:
                *reinterpret_cast<int32_t*>(p) = int32_t(v);
                break;
            case DT_FLOAT32:
                *reinterpret_cast<float*>(p) = float(v);
                break;
            default:
                *reinterpret_cast<double*>(p) = v;
                break;
        }
    }
    nim->sform_code = NIFTI_XFORM_SCANNER_ANAT;
    nim->sto_xyz = fixtureSform(f.oblique);
    nim->pixdim[1] = nim->dx = 0.5;
    nim->pixdim[2] = nim->dy = 0.75;
    nim->pixdim[3] = nim->dz = 2.0;
    nim->scl_slope = f.slope;
    nim->scl_inter = f.intercept;
    nim->xyz_units = f.units;
    ASSERT_EQ(nifti_set_filenames(nim, path.c_str(), 0, 1), 0);
    nifti_image_write(nim);
    nifti_image_free(nim);
    ASSERT_TRUE(fs::exists(path)) << path;
}

constexpr auto world = test::worldPosition;

void expectFixture(const fs::path& path, const Fixture& f, int64_t volume = 0) {
    SCOPED_TRACE(path.string());
    RawOptions o;
    if (f.volumes > 1) o.volume = volume;
    auto src = openRawFamily(path.string(), o);
    const VolumeInfo& info = src->info();
    EXPECT_EQ(info.format, "nifti");
    EXPECT_EQ(info.dims, (std::array<int64_t, 3>{5, 4, 3}));
    // The sform in LPS: x and y negated; micrometres scaled to mm.
    const double unit = f.units == NIFTI_UNITS_MICRON ? 0.001 : 1.0;
    const nifti_dmat44 m = fixtureSform(f.oblique);
    for (const auto& ijk : {std::array<int, 3>{0, 0, 0}, {4, 3, 2}, {1, 2, 0}}) {
        const auto p = world(info, ijk[0], ijk[1], ijk[2]);
        for (int r = 0; r < 3; ++r) {
            double ras = m.m[r][3];
            for (int c = 0; c < 3; ++c) ras += m.m[r][c] * ijk[size_t(c)];
            EXPECT_NEAR(p[size_t(r)], (r < 2 ? -ras : ras) * unit, 1e-9) << r;
        }
    }
    const std::vector<float> v = test::readAllPlanes(*src);
    const bool scaled = f.slope != 0 && (f.slope != 1 || f.intercept != 0);
    for (int64_t n = 0; n < 60; ++n) {
        const double s = stored(n + 60 * volume, f.datatype);
        const double expected = scaled ? f.slope * s + f.intercept : s;
        ASSERT_EQ(v[size_t(n)], float(expected)) << n;
    }
}

TEST(Nifti, EveryScalarTypeReadsBackExactly) {
    test::TempDir dir;
    for (int dt :
         {DT_UINT8, DT_INT8, DT_UINT16, DT_INT16, DT_UINT32, DT_INT32, DT_FLOAT32, DT_FLOAT64}) {
        Fixture f;
        f.datatype = dt;
        const fs::path path = dir / str("t", dt, ".nii");
        writeFixture(path, f);
        expectFixture(path, f);
    }
}

TEST(Nifti, ScaledObliqueCompressedPairedAnd4DFilesReadBackExactly) {
    test::TempDir dir;
    Fixture scaled;
    scaled.slope = 0.5;
    scaled.intercept = -1024;
    writeFixture(dir / "scaled.nii.gz", scaled);
    expectFixture(dir / "scaled.nii.gz", scaled);
    EXPECT_EQ(openRawFamily((dir / "scaled.nii.gz").string(), {})->info().dtype, DType::Float32);

    Fixture oblique;
    oblique.oblique = true;
    oblique.units = NIFTI_UNITS_MICRON;
    writeFixture(dir / "oblique.hdr", oblique);
    EXPECT_TRUE(fs::exists(dir / "oblique.img"));
    expectFixture(dir / "oblique.hdr", oblique);

    Fixture series;
    series.volumes = 4;
    series.datatype = DT_UINT16;
    for (const char* name : {"series.nii", "series.nii.gz"}) {
        writeFixture(dir / name, series);
        for (int64_t t = 0; t < 4; ++t) expectFixture(dir / name, series, t);
        const std::string none = errorOf([&] { openRawFamily((dir / name).string(), {}); });
        EXPECT_THAT(none, HasSubstr("a 4D NIfTI of 4 volumes of 5x4x3"));
        EXPECT_THAT(none, HasSubstr("option 'volume' T (0..3)"));
        RawOptions past;
        past.volume = 4;
        EXPECT_THAT(errorOf([&] { openRawFamily((dir / name).string(), past); }),
                    HasSubstr("option 'volume' 4 is not one of its 4 volumes"));
    }
}

/// @p bytes with the 2- and 4-byte fields of a NIfTI-1 header and its int16 data swapped:
/// the file a big-endian machine writes.
std::string bigEndianCopy(const fs::path& littleEndian) {
    std::string bytes = test::fileBytes(littleEndian);
    nifti_1_header h;
    std::memcpy(&h, bytes.data(), sizeof h);
    const int64_t voxOffset = int64_t(h.vox_offset);
    nifti_swap_as_nifti1(&h);
    std::memcpy(bytes.data(), &h, sizeof h);
    for (size_t i = size_t(voxOffset); i + 1 < bytes.size(); i += 2)
        std::swap(bytes[i], bytes[i + 1]);
    return bytes;
}

TEST(Nifti, BigEndianFilesReadBackExactly) {
    test::TempDir dir;
    Fixture f;  // int16
    f.slope = 2;
    f.intercept = 1;
    writeFixture(dir / "le.nii", f);
    test::writeBytes(dir / "be.nii", bigEndianCopy(dir / "le.nii"));
    expectFixture(dir / "be.nii", f);
}

TEST(Nifti, DamagedOrUnsupportedFilesAreClearErrors) {
    test::TempDir dir;
    Fixture f;
    writeFixture(dir / "good.nii", f);
    const std::string good = test::fileBytes(dir / "good.nii");
    struct Case {
        std::string name, bytes, expected;
    };
    std::string wrongSize = good;
    wrongSize[0] = 7;  // sizeof_hdr neither 348 nor 540 in either byte order
    std::string badRank = good;
    {
        nifti_1_header h;
        std::memcpy(&h, badRank.data(), sizeof h);
        h.dim[0] = 9;
        std::memcpy(badRank.data(), &h, sizeof h);
    }
    std::string fiveD = good;
    {
        nifti_1_header h;
        std::memcpy(&h, fiveD.data(), sizeof h);
        h.dim[0] = 5;
        h.dim[4] = 1;
        h.dim[5] = 2;
        std::memcpy(fiveD.data(), &h, sizeof h);
    }
    std::string badType = good;
    {
        nifti_1_header h;
        std::memcpy(&h, badType.data(), sizeof h);
        h.datatype = 77;
        std::memcpy(badType.data(), &h, sizeof h);
    }
    std::string complex = good;
    {
        nifti_1_header h;
        std::memcpy(&h, complex.data(), sizeof h);
        h.datatype = DT_COMPLEX64;
        h.bitpix = 64;
        std::memcpy(complex.data(), &h, sizeof h);
    }
    const std::vector<Case> cases = {
        {"cut.nii", good.substr(0, 200), "not a valid NIfTI header"},
        {"size.nii", wrongSize, "sizeof_hdr is neither 348 nor 540"},
        {"rank.nii", badRank, "dim[0] is 9"},
        {"short.nii", good.substr(0, good.size() - 10), "(truncated)"},
        {"long.nii", good + "trailing", "8 trailing bytes"},
        {"five.nii", fiveD, "dimension 5 has 2 entries"},
        {"complex.nii", complex, "is not a supported scalar type"},
        {"type.nii", badType, "datatype 77 is none of NIfTI's"},
    };
    for (const Case& c : cases) {
        test::writeBytes(dir / c.name, c.bytes);
        const std::string err =
            errorOf([&] { test::readAllPlanes(*openRawFamily((dir / c.name).string(), {})); });
        EXPECT_THAT(err, HasSubstr(c.name)) << c.name;
        EXPECT_THAT(err, HasSubstr(c.expected)) << c.name;
    }
    fs::remove(dir / "good.nii");
    writeFixture(dir / "pair.hdr", f);
    fs::remove(dir / "pair.img");
    EXPECT_THAT(errorOf([&] { openRawFamily((dir / "pair.hdr").string(), {}); }),
                HasSubstr("pair.img: data file not found (named by"));
}

TEST(Nifti, InfoDescribesAFileBeforeConversionAndConvertTakesAVolume) {
    test::TempDir dir;
    Fixture series;
    series.volumes = 4;
    series.datatype = DT_UINT16;
    writeFixture(dir / "bold.nii.gz", series);
    const test::CommandResult info = test::volcastCommand("info " + test::q(dir / "bold.nii.gz"));
    ASSERT_EQ(info.exitCode, 0) << info.output;
    EXPECT_THAT(info.output, HasSubstr("(nifti, uint16)"));
    EXPECT_THAT(info.output, HasSubstr("dims:         5 x 4 x 3 voxels"));
    EXPECT_THAT(info.output, HasSubstr("spacing:      0.5 x 0.75 x 2 mm"));
    EXPECT_THAT(info.output, HasSubstr("origin:       -10, 20, 30 mm (LPS)"));
    EXPECT_THAT(info.output, HasSubstr("volume: 0 of 4 (4D)"));
    const std::string store = test::q(dir / "b.volcast");
    const test::CommandResult none =
        test::volcastCommand("convert " + test::q(dir / "bold.nii.gz") + " -q -o " + store);
    EXPECT_NE(none.exitCode, 0);
    EXPECT_THAT(none.output, HasSubstr("pick one with --volume T (0..3)"));
    const test::CommandResult two = test::volcastCommand(
        "convert " + test::q(dir / "bold.nii.gz") + " --volume 2 --background none -q -o " + store);
    ASSERT_EQ(two.exitCode, 0) << two.output;
    const test::CommandResult stored = test::volcastCommand("info " + store + " --json");
    EXPECT_THAT(stored.output, HasSubstr("\"volume\": \"2 of 4 (4D)\""));
}

/// dcm2niix's NIfTI of @p series (converted here) and volcast's reading of the DICOM files hold
/// the same values at the same world positions.
void expectDcm2niixMatchesDicom(const std::string& series) {
    SCOPED_TRACE(series);
    test::TempDir dir;
    const test::CommandResult r =
        test::shellCommand(str("dcm2niix -z y -b n -f out -o ", test::q(dir.path()), " ",
                               test::q(test::dataDir() / series)));
    ASSERT_EQ(r.exitCode, 0) << "dcm2niix (tools/setup.sh installs it): " << r.output;
    auto nifti = openInput({(dir / "out.nii.gz").string()}, {});
    auto dicom = openInput({(test::dataDir() / series).string()}, {});
    ASSERT_EQ(dicom->info().dims[0] * dicom->info().dims[1] * dicom->info().dims[2],
              nifti->info().dims[0] * nifti->info().dims[1] * nifti->info().dims[2]);
    const test::WorldComparison c =
        test::compareAtWorldPositions(*dicom, *nifti, [](float x, float y) { return x == y; });
    EXPECT_EQ(c.outside, 0);
    EXPECT_LT(c.maxOffGridMm, 1e-3);
    EXPECT_EQ(c.differing, 0);
}

TEST(Nifti, Dcm2niixOutputOfRealSeriesMatchesTheDicomFiles) {
    VOLCAST_REQUIRE_DATA("ct_atcm_phantom_ge");
    VOLCAST_REQUIRE_DATA("mr_acr_phantom_siemens");
    expectDcm2niixMatchesDicom("ct_atcm_phantom_ge");
    expectDcm2niixMatchesDicom("mr_acr_phantom_siemens");
}

}  // namespace
}  // namespace volcast
