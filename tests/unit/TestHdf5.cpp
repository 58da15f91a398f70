// HDF5 input: files written here with the HDF5 library (every numeric type, chunked with gzip
// and contiguous, the Data Exchange layout, element_size_um), read back through openInput()
// and the binary; wrong paths list the candidates, damaged files name themselves.
#include "Hdf5Fixture.h"
#include "TestSupport.h"
#include "converters/OpenInput.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <hdf5.h>
#include <zlib.h>

#include <array>

namespace volcast {
namespace {

namespace fs = std::filesystem;
using test::CommandResult;
using test::DatasetSpec;
using test::q;
using test::writeHdf5;
using ::testing::HasSubstr;

/// What value(index) of writeHdf5 reads back as through T.
template <typename T>
std::vector<float> expected(hsize_t n) {
    std::vector<float> out(n);
    for (hsize_t i = 0; i < n; ++i) out[i] = float(T(double(i % 5000) * 1.5 - 300));
    return out;
}

std::unique_ptr<VolumeSource> open(const std::string& input, RawOptions raw = {}) {
    InputOptions o;
    o.raw = raw;
    EXPECT_EQ(inputKind({input}, raw), InputKind::Hdf5) << input;
    return openInput({input}, o);
}

/// @p type is the file's type; @p memory the native type of T when the file's differs
/// (big-endian files).
/// The error of opening and reading all of @p input ("" when there is none).
/// Writes @p bytes as the stored chunk at @p offset of "/v" in @p path, as they are: the
/// filters of @p filterMask (bit set: that filter skipped) are not run on them.
void writeRawChunk(const fs::path& path, std::array<hsize_t, 3> offset, uint32_t filterMask,
                   const void* bytes, size_t size) {
    const hid_t file = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    const hid_t ds = H5Dopen2(file, "/v", H5P_DEFAULT);
    EXPECT_GE(H5Dwrite_chunk(ds, H5P_DEFAULT, filterMask, offset.data(), size, bytes), 0);
    H5Dclose(ds);
    H5Fclose(file);
}

std::string readError(const std::string& input) {
    return test::errorOf([&] {
        auto src = open(input);
        test::readAllPlanes(*src);
    });
}

template <typename T>
void expectRoundTrip(const fs::path& dir, const std::string& label, hid_t type, DType dtype,
                     std::vector<hsize_t> chunk, int gzip, hid_t memory = -1) {
    SCOPED_TRACE(label);
    const fs::path p = dir / (label + ".h5");
    writeHdf5<T>(p, {{"/volume", type, {5, 17, 23}, chunk, gzip, {}, memory}});
    auto src = open(p.string());
    EXPECT_EQ(src->info().dims, (std::array<int64_t, 3>{23, 17, 5}));
    EXPECT_EQ(src->info().dtype, dtype);
    EXPECT_EQ(src->info().format, "hdf5");
    EXPECT_EQ(test::readAllPlanes(*src), expected<T>(5 * 17 * 23));
}

TEST(Hdf5, EveryNumericTypeChunkedOrContiguousReadsBackExactly) {
    test::TempDir dir;
    expectRoundTrip<uint8_t>(dir.path(), "u8", H5T_NATIVE_UCHAR, DType::UInt8, {}, 0);
    expectRoundTrip<int8_t>(dir.path(), "i8", H5T_NATIVE_SCHAR, DType::Int8, {}, 0);
    expectRoundTrip<uint16_t>(dir.path(), "u16", H5T_NATIVE_USHORT, DType::UInt16, {2, 8, 8}, 4);
    expectRoundTrip<int16_t>(dir.path(), "i16", H5T_STD_I16BE, DType::Int16, {5, 5, 5}, 1,
                             H5T_NATIVE_SHORT);
    expectRoundTrip<uint32_t>(dir.path(), "u32", H5T_NATIVE_UINT, DType::UInt32, {}, 0);
    expectRoundTrip<int32_t>(dir.path(), "i32", H5T_NATIVE_INT, DType::Int32, {3, 17, 23}, 0);
    expectRoundTrip<int64_t>(dir.path(), "i64", H5T_NATIVE_LLONG, DType::Float64, {}, 0);
    expectRoundTrip<float>(dir.path(), "f32", H5T_NATIVE_FLOAT, DType::Float32, {1, 17, 23}, 6);
    expectRoundTrip<double>(dir.path(), "f64", H5T_IEEE_F64BE, DType::Float64, {}, 0,
                            H5T_NATIVE_DOUBLE);
}

TEST(Hdf5, TheDatasetIsNamedOrFoundAndAWrongNameListsTheCandidates) {
    test::TempDir dir;
    const fs::path dx = dir / "tomo.h5";
    writeHdf5<uint16_t>(dx, {{"/exchange/data", H5T_NATIVE_USHORT, {4, 6, 8}, {}, 0, {}},
                             {"/exchange/data_white", H5T_NATIVE_USHORT, {2, 6, 8}, {}, 0, {}},
                             {"/exchange/theta", H5T_NATIVE_USHORT, {4}, {}, 0, {}}});
    EXPECT_EQ(open(dx.string())->info().dims, (std::array<int64_t, 3>{8, 6, 4}));
    EXPECT_EQ(open(dx.string() + ":/exchange/data_white")->info().dims[2], 2);
    EXPECT_EQ(open(dx.string())->info().metadata.at("hdf5Dataset"), "/exchange/data");

    const fs::path two = dir / "two.h5";
    writeHdf5<float>(two, {{"/a", H5T_NATIVE_FLOAT, {3, 4, 5}, {}, 0, {}},
                           {"/group/b", H5T_NATIVE_FLOAT, {2, 4, 5}, {}, 0, {}}});
    EXPECT_THAT(test::errorOf([&] { open(two.string()); }),
                HasSubstr("two.h5: several 3D datasets; name one as " + two.string() +
                          ":/path/to/dataset (datasets: /a (3 x 4 x 5), /group/b (2 x 4 x 5))"));
    EXPECT_THAT(test::errorOf([&] { open(two.string() + ":/group/c"); }),
                HasSubstr("two.h5:/group/c: no such dataset (datasets: /a (3 x 4 x 5)"));
    EXPECT_THAT(test::errorOf([&] { open(dx.string() + ":/exchange/theta"); }),
                HasSubstr("tomo.h5:/exchange/theta: a dataset of rank 1"));
    EXPECT_EQ(open(two.string() + ":/group/b")->info().dims[2], 2);
}

TEST(Hdf5, ElementSizeGivesTheSpacingElseSpacingOption) {
    test::TempDir dir;
    const fs::path p = dir / "cells.h5";
    writeHdf5<uint8_t>(p, {{"/raw", H5T_NATIVE_UCHAR, {3, 4, 5}, {}, 0, {2.0, 0.25, 0.5}}});
    const auto s = open(p.string())->info().spacingMm;
    EXPECT_DOUBLE_EQ(s[0], 0.5e-3);  // x is the last of z, y, x
    EXPECT_DOUBLE_EQ(s[1], 0.25e-3);
    EXPECT_DOUBLE_EQ(s[2], 2e-3);

    const fs::path plain = dir / "plain.h5";
    writeHdf5<uint8_t>(plain, {{"/raw", H5T_NATIVE_UCHAR, {3, 4, 5}, {}, 0, {}}});
    RawOptions o;
    o.spacingMm = {{0.7, 0.8, 0.9}};
    EXPECT_EQ(open(plain.string(), o)->info().spacingMm, (std::array<double, 3>{0.7, 0.8, 0.9}));

    const fs::path bad = dir / "bad.h5";
    writeHdf5<uint8_t>(bad, {{"/raw", H5T_NATIVE_UCHAR, {3, 4, 5}, {}, 0, {1, -1, 1}}});
    EXPECT_THAT(test::errorOf([&] { open(bad.string()); }),
                HasSubstr("bad.h5:/raw: element_size_um holds -1, not a positive size"));
}

TEST(Hdf5, DamagedFilesAndUnsupportedTypesGiveErrorsThatNameThem) {
    test::TempDir dir;
    const fs::path whole = dir / "whole.h5";
    writeHdf5<uint16_t>(whole, {{"/v", H5T_NATIVE_USHORT, {40, 30, 30}, {4, 30, 30}, 6, {}}});
    std::string bytes = test::fileBytes(whole);
    // Cut short: the header survives, the chunks at the end are gone.
    test::writeBytes(dir / "cut.h5", bytes.substr(0, bytes.size() / 2));
    const std::string cut = readError((dir / "cut.h5").string());
    EXPECT_THAT(cut, HasSubstr("cut.h5"));

    // A damaged chunk: it does not inflate to the chunk's bytes.
    std::string damaged = bytes;
    for (size_t i = bytes.size() - 2000; i < bytes.size() - 1000; ++i) damaged[i] = char(i);
    test::writeBytes(dir / "damaged.h5", damaged);
    EXPECT_THAT(readError((dir / "damaged.h5").string()),
                HasSubstr("damaged.h5:/v: the chunk at ("));

    // A chunk stored unfiltered in fewer bytes than it holds: HDF5 1.10 would copy the chunk's
    // size out of the shorter buffer (found by FuzzHdf5 with the filter message gone). Written
    // here as a direct chunk write that skips the dataset's gzip filter (filter mask 1).
    const fs::path shortChunk = dir / "short-chunk.h5";
    writeHdf5<uint16_t>(shortChunk, {{"/v", H5T_NATIVE_USHORT, {4, 6, 8}, {2, 3, 4}, 6, {}}});
    const uint16_t few[5] = {1, 2, 3, 4, 5};
    writeRawChunk(shortChunk, {2, 3, 4}, 1, few, sizeof few);
    EXPECT_THAT(readError(shortChunk.string()),
                HasSubstr("short-chunk.h5:/v: the chunk at (2, 3, 4) is stored in 10 bytes but "
                          "holds 48"));

    // Chunks far larger than the dataset: HDF5 would allocate a whole chunk (1.6 GB) to read
    // one (found by FuzzHdf5). Created without data, so that nothing here allocates it either.
    const fs::path hugeChunks = dir / "huge-chunks.h5";
    {
        const hid_t file = H5Fcreate(hugeChunks.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
        const hsize_t dims[3] = {4, 6, 8}, chunk[3] = {1, 40000, 40000};
        const hsize_t growable[3] = {H5S_UNLIMITED, H5S_UNLIMITED, H5S_UNLIMITED};
        const hid_t space = H5Screate_simple(3, dims, growable);  // chunks may exceed the dims
        const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
        H5Pset_chunk(dcpl, 3, chunk);
        const hid_t ds =
            H5Dcreate2(file, "/v", H5T_NATIVE_UCHAR, space, H5P_DEFAULT, dcpl, H5P_DEFAULT);
        EXPECT_GE(ds, 0);
        H5Dclose(ds);
        H5Pclose(dcpl);
        H5Sclose(space);
        H5Fclose(file);
    }
    EXPECT_THAT(
        test::errorOf([&] { open(hugeChunks.string()); }),
        HasSubstr("huge-chunks.h5:/v: chunks of 1 x 40000 x 40000 for a dataset of 4 x 6 x 8"));

    // A deflated chunk that inflates to fewer bytes than the chunk holds: HDF5 1.10 copies the
    // chunk's size out of the shorter result (found by FuzzHdf5).
    const fs::path shortDeflate = dir / "short-deflate.h5";
    writeHdf5<uint16_t>(shortDeflate, {{"/v", H5T_NATIVE_USHORT, {4, 6, 8}, {2, 3, 4}, 6, {}}});
    uLongf size = compressBound(sizeof few);
    std::vector<Bytef> deflated(size);
    ASSERT_EQ(compress2(deflated.data(), &size, reinterpret_cast<const Bytef*>(few), sizeof few, 6),
              Z_OK);
    writeRawChunk(shortDeflate, {0, 3, 0}, 0, deflated.data(), size);
    EXPECT_THAT(readError(shortDeflate.string()),
                HasSubstr("short-deflate.h5:/v: the chunk at (0, 3, 0) decodes to 10 bytes but "
                          "holds 48"));

    const fs::path strings = dir / "strings.h5";
    {
        const hid_t file = H5Fcreate(strings.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
        const hsize_t dims[3] = {2, 2, 2};
        const hid_t space = H5Screate_simple(3, dims, nullptr);
        const hid_t type = H5Tcopy(H5T_C_S1);
        H5Tset_size(type, 4);
        const hid_t ds =
            H5Dcreate2(file, "/names", type, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
        H5Dclose(ds);
        H5Tclose(type);
        H5Sclose(space);
        H5Fclose(file);
    }
    EXPECT_THAT(test::errorOf([&] { open(strings.string()); }),
                HasSubstr("strings.h5:/names: a 4-byte non-numeric type"));

    // Found by FuzzHdf5: a damaged local heap whose size HDF5 1.10 allocates, then uses the
    // null of the failed allocation (SIGSEGV). The file is probed in a child process first.
    const fs::path crasher =
        fs::path(VOLCAST_SOURCE_DIR) / "tests/fuzz/regressions" / "hdf5-metadata-cache-null.h5";
    EXPECT_THAT(test::errorOf([&] { openInput({crasher.string()}, InputOptions{}); }),
                HasSubstr("hdf5-metadata-cache-null.h5: damaged: the HDF5 library crashed"));

    // Through the binary: a clear error, a non-zero exit, nothing written.
    test::expectConvertRefused(strings, dir / "s.volcast",
                               "strings.h5:/names: a 4-byte non-numeric type");
}

TEST(Hdf5, ConvertAndInfoReadTheDataExchangeDataset) {
    test::TempDir dir;
    const fs::path p = dir / "scan.h5";
    writeHdf5<int16_t>(
        p, {{"/exchange/data", H5T_NATIVE_SHORT, {20, 24, 28}, {8, 8, 8}, 4, {5, 5, 5}}});
    const CommandResult info = test::volcastCommand("info " + q(p));
    EXPECT_EQ(info.exitCode, 0) << info.output;
    EXPECT_THAT(info.output, HasSubstr("(hdf5, int16)"));
    EXPECT_THAT(info.output, HasSubstr("dims:         28 x 24 x 20 voxels"));
    EXPECT_THAT(info.output, HasSubstr("spacing:      0.005 x 0.005 x 0.005 mm"));
    const CommandResult c = test::volcastCommand("convert " + q(p.string() + ":/exchange/data") +
                                                 " -q -o " + q(dir / "s.volcast"));
    EXPECT_EQ(c.exitCode, 0) << c.output;
    EXPECT_TRUE(fs::exists(dir / "s.volcast" / "manifest.json"));
}

}  // namespace
}  // namespace volcast
