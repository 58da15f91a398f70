// Raw-family readers: headerless raw (plain and gzip), MetaImage, NRRD, slice stacks.
// Small files with known values are written to a TempDir and read back exactly.

#include "converters/raw/RawReader.h"

#include "core/Error.h"
#include "TestSupport.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <limits>
#include <numeric>

namespace volcast {
namespace {

using test::TempDir;
using testing::HasSubstr;

using Bytes = std::vector<uint8_t>;

// --- helpers --------------------------------------------------------------------------------

void writeFile(const std::filesystem::path& path, const Bytes& bytes) {
    std::ofstream out(path, std::ios::binary);
    out.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
    ASSERT_TRUE(out.good()) << path;
}

void writeText(const std::filesystem::path& path, const std::string& text) {
    writeFile(path, Bytes(text.begin(), text.end()));
}

Bytes concat(Bytes a, const Bytes& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
}

Bytes textBytes(const std::string& s) {
    return Bytes(s.begin(), s.end());
}

/// The bytes of @p values in the given byte order.
template <typename T>
Bytes encode(const std::vector<T>& values, bool bigEndian = false) {
    Bytes out(values.size() * sizeof(T));
    for (size_t i = 0; i < values.size(); ++i) {
        uint8_t b[sizeof(T)];
        std::memcpy(b, &values[i], sizeof(T));
        if (bigEndian) std::reverse(b, b + sizeof(T));  // the test machines are little endian
        std::memcpy(out.data() + i * sizeof(T), b, sizeof(T));
    }
    return out;
}

void writeGzip(const std::filesystem::path& path, const Bytes& bytes) {
    gzFile gz = gzopen(path.c_str(), "wb");
    ASSERT_NE(gz, nullptr) << path;
    if (!bytes.empty()) {
        ASSERT_EQ(gzwrite(gz, bytes.data(), unsigned(bytes.size())), int(bytes.size()));
    }
    ASSERT_EQ(gzclose(gz), Z_OK);
}

Bytes zlibCompress(const Bytes& bytes) {
    uLongf size = compressBound(uLong(bytes.size()));
    Bytes out(size);
    EXPECT_EQ(compress2(out.data(), &size, bytes.data(), uLong(bytes.size()), 6), Z_OK);
    out.resize(size);
    return out;
}

struct Volume {
    VolumeInfo info;
    std::vector<float> values;
};

Volume readVolume(const std::filesystem::path& path, const RawOptions& options = {}) {
    auto source = openRawFamily(path.string(), options);
    Volume v{source->info(), test::readAllPlanes(*source)};
    EXPECT_EQ(source->nextPlane(), v.info.dims[2]);
    return v;
}

template <typename T>
std::vector<float> asFloats(const std::vector<T>& values) {
    return std::vector<float>(values.begin(), values.end());
}

std::vector<uint8_t> ramp8(size_t n, uint8_t start = 0) {
    std::vector<uint8_t> v(n);
    std::iota(v.begin(), v.end(), start);
    return v;
}

std::vector<int16_t> ramp16(size_t n, int16_t start = -1000, int16_t step = 37) {
    std::vector<int16_t> v(n);
    for (size_t i = 0; i < n; ++i) v[i] = int16_t(start + int16_t(i) * step);
    return v;
}

RawOptions rawOptions(std::array<int64_t, 3> dims, DType dtype) {
    RawOptions o;
    o.dims = dims;
    o.dtype = dtype;
    return o;
}

/// Runs @p f, which must throw volcast::Error of @p category whose message holds every part.
template <typename F>
void expectError(F&& f, ErrorCategory category, std::initializer_list<std::string> parts) {
    try {
        f();
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), category)
            << "category " << toString(e.category()) << ": " << e.message();
        for (const std::string& part : parts) EXPECT_THAT(e.message(), HasSubstr(part));
        return;
    } catch (const std::exception& e) {
        ADD_FAILURE() << "threw a non-volcast exception: " << e.what();
        return;
    }
    ADD_FAILURE() << "no error was thrown";
}

#define EXPECT_VOLCAST_ERROR(statement, category, ...)            \
    do {                                                          \
        SCOPED_TRACE(#statement);                                 \
        expectError([&] { statement; }, category, {__VA_ARGS__}); \
    } while (false)

// --- DType ----------------------------------------------------------------------------------

TEST(DType, SizesAndNames) {
    EXPECT_EQ(dtypeSize(DType::UInt8), 1);
    EXPECT_EQ(dtypeSize(DType::Int8), 1);
    EXPECT_EQ(dtypeSize(DType::UInt16), 2);
    EXPECT_EQ(dtypeSize(DType::Int16), 2);
    EXPECT_EQ(dtypeSize(DType::UInt32), 4);
    EXPECT_EQ(dtypeSize(DType::Int32), 4);
    EXPECT_EQ(dtypeSize(DType::Float32), 4);
    EXPECT_EQ(dtypeSize(DType::Float64), 8);
    for (DType t : {DType::UInt8, DType::Int8, DType::UInt16, DType::Int16, DType::UInt32,
                    DType::Int32, DType::Float32, DType::Float64}) {
        EXPECT_EQ(parseDType(toString(t), "test"), t) << toString(t);
    }
    EXPECT_STREQ(toString(DType::Int16), "int16");
    EXPECT_TRUE(dtypeExactInFloat(DType::UInt16));
    EXPECT_TRUE(dtypeExactInFloat(DType::Float32));
    EXPECT_FALSE(dtypeExactInFloat(DType::Int32));
    EXPECT_FALSE(dtypeExactInFloat(DType::Float64));
}

TEST(DType, ParsesAliasesCaseInsensitively) {
    EXPECT_EQ(parseDType("uchar", "t"), DType::UInt8);
    EXPECT_EQ(parseDType("Unsigned  Char", "t"), DType::UInt8);
    EXPECT_EQ(parseDType("char", "t"), DType::Int8);
    EXPECT_EQ(parseDType("signed char", "t"), DType::Int8);
    EXPECT_EQ(parseDType("MET_USHORT", "t"), DType::UInt16);
    EXPECT_EQ(parseDType("met_short", "t"), DType::Int16);
    EXPECT_EQ(parseDType("short int", "t"), DType::Int16);
    EXPECT_EQ(parseDType("signed short int", "t"), DType::Int16);
    EXPECT_EQ(parseDType("unsigned short int", "t"), DType::UInt16);
    EXPECT_EQ(parseDType("uint16_t", "t"), DType::UInt16);
    EXPECT_EQ(parseDType(" int ", "t"), DType::Int32);
    EXPECT_EQ(parseDType("unsigned int", "t"), DType::UInt32);
    EXPECT_EQ(parseDType("MET_UINT", "t"), DType::UInt32);
    EXPECT_EQ(parseDType("FLOAT", "t"), DType::Float32);
    EXPECT_EQ(parseDType("double", "t"), DType::Float64);
    EXPECT_EQ(parseDType("MET_DOUBLE", "t"), DType::Float64);
}

TEST(DType, UnknownNameIsAUsageErrorListingTheNames) {
    EXPECT_VOLCAST_ERROR(parseDType("uint12", "--dtype"), ErrorCategory::Usage, "--dtype",
                         "unknown dtype 'uint12'", "uint8", "float64", "MET_USHORT");
    EXPECT_VOLCAST_ERROR(parseDType("long long", "--dtype"), ErrorCategory::Usage, "long long");
}

// --- checkedVoxelCount and names --------------------------------------------------------------

TEST(RawReader, CheckedVoxelCount) {
    EXPECT_EQ(checkedVoxelCount({2, 3, 4}, "x"), 24);
    EXPECT_EQ(checkedVoxelCount({1 << 16, 1 << 16, 1 << 16}, "x"), int64_t(1) << 48);
    EXPECT_VOLCAST_ERROR(checkedVoxelCount({10, 0, 5}, "scan.raw"), ErrorCategory::Input,
                         "scan.raw", "10x0x5", "zero");
    EXPECT_VOLCAST_ERROR(checkedVoxelCount({10, -2, 5}, "scan.raw"), ErrorCategory::Input,
                         "scan.raw", "negative");
    EXPECT_VOLCAST_ERROR(checkedVoxelCount({1 << 16, 1 << 16, (1 << 16) + 1}, "big.raw"),
                         ErrorCategory::Input, "big.raw", "2^48");
    const int64_t huge = std::numeric_limits<int64_t>::max() / 2;
    EXPECT_VOLCAST_ERROR(checkedVoxelCount({huge, huge, 3}, "huge.raw"), ErrorCategory::Input,
                         "huge.raw", "overflow");
}

TEST(RawNaming, ParsesOpenSciVisNames) {
    using Result = std::pair<std::array<int64_t, 3>, DType>;
    EXPECT_EQ(parseSciVisName("bonsai_256x256x256_uint8.raw"),
              (Result{{256, 256, 256}, DType::UInt8}));
    EXPECT_EQ(parseSciVisName("/data/a_b/foo_64x64x93_uint16.raw.gz"),
              (Result{{64, 64, 93}, DType::UInt16}));
    EXPECT_EQ(parseSciVisName("x_512x512x512_float32.raw"),
              (Result{{512, 512, 512}, DType::Float32}));
    EXPECT_EQ(parseSciVisName("my_ct_scan_3x4x5_int16.raw"), (Result{{3, 4, 5}, DType::Int16}));
    EXPECT_EQ(parseSciVisName("a_1x2x3_int8.raw"), (Result{{1, 2, 3}, DType::Int8}));
    EXPECT_EQ(parseSciVisName("a_1x2x3_uint32.raw"), (Result{{1, 2, 3}, DType::UInt32}));
    EXPECT_EQ(parseSciVisName("a_1x2x3_int32.RAW"), (Result{{1, 2, 3}, DType::Int32}));
    EXPECT_EQ(parseSciVisName("a_1x2x3_float64.raw"), (Result{{1, 2, 3}, DType::Float64}));
}

TEST(RawNaming, RejectsOtherNames) {
    EXPECT_FALSE(parseSciVisName("bonsai.raw"));
    EXPECT_FALSE(parseSciVisName("bonsai_256x256_uint8.raw"));
    EXPECT_FALSE(parseSciVisName("bonsai_256x256x256x2_uint8.raw"));
    EXPECT_FALSE(parseSciVisName("bonsai_256x256x256_uint12.raw"));
    EXPECT_FALSE(parseSciVisName("bonsai_256x256x256_uint8.dat"));
    EXPECT_FALSE(parseSciVisName("bonsai_256x0x256_uint8.raw"));
    EXPECT_FALSE(parseSciVisName("bonsai_256xx256_uint8.raw"));
    EXPECT_FALSE(parseSciVisName("bonsai_-1x2x3_uint8.raw"));
    EXPECT_FALSE(parseSciVisName("_256x256x256_uint8.raw"));
    EXPECT_FALSE(parseSciVisName("bonsai_256x256x256_uint8"));
}

// --- headerless raw -------------------------------------------------------------------------

template <typename T>
void checkRawRoundTrip(DType dtype, const std::vector<T>& values) {
    ASSERT_EQ(values.size(), 24u);
    for (bool big : {false, true}) {
        SCOPED_TRACE(std::string(toString(dtype)) + (big ? " big endian" : " little endian"));
        TempDir dir;
        const auto path = dir / "vol.bin";
        writeFile(path, encode(values, big));
        RawOptions options = rawOptions({4, 3, 2}, dtype);
        options.bigEndian = big;
        const Volume v = readVolume(path, options);
        EXPECT_EQ(v.info.dims, (std::array<int64_t, 3>{4, 3, 2}));
        EXPECT_EQ(v.info.dtype, dtype);
        EXPECT_EQ(v.info.format, "raw");
        EXPECT_EQ(v.info.source, path.string());
        EXPECT_EQ(v.values, asFloats(values));
    }
}

TEST(RawReader, ReadsEveryDTypeInBothByteOrders) {
    std::vector<uint8_t> u8 = ramp8(24, 230);  // wraps past 255
    std::vector<int8_t> i8(24);
    std::vector<uint16_t> u16(24);
    std::vector<int16_t> i16(24);
    std::vector<uint32_t> u32(24);
    std::vector<int32_t> i32(24);
    std::vector<float> f32(24);
    std::vector<double> f64(24);
    for (int i = 0; i < 24; ++i) {
        i8[i] = int8_t(-128 + i * 11);
        u16[i] = uint16_t(65535 - i * 2731);
        i16[i] = int16_t(-32768 + i * 2849);
        u32[i] = uint32_t(4000000000u - uint32_t(i) * 123456789u);
        i32[i] = int32_t(-2000000000 + int64_t(i) * 170000000);  // no int overflow
        f32[i] = -3.25f + float(i) * 0.375f;
        f64[i] = -1e6 + i * 0.5;
    }
    checkRawRoundTrip(DType::UInt8, u8);
    checkRawRoundTrip(DType::Int8, i8);
    checkRawRoundTrip(DType::UInt16, u16);
    checkRawRoundTrip(DType::Int16, i16);
    checkRawRoundTrip(DType::UInt32, u32);
    checkRawRoundTrip(DType::Int32, i32);
    checkRawRoundTrip(DType::Float32, f32);
    checkRawRoundTrip(DType::Float64, f64);
}

TEST(RawReader, SkipsAnOffset) {
    TempDir dir;
    const auto values = ramp16(2 * 3 * 4);
    writeFile(dir / "scan.raw", concat(textBytes("HEADER-16-BYTES!"), encode(values)));
    RawOptions options = rawOptions({2, 3, 4}, DType::Int16);
    options.offsetBytes = 16;
    options.spacingMm = std::array<double, 3>{0.5, 0.5, 2};
    options.modality = "ct";
    const Volume v = readVolume(dir / "scan.raw", options);
    EXPECT_EQ(v.values, asFloats(values));
    EXPECT_EQ(v.info.spacingMm, (std::array<double, 3>{0.5, 0.5, 2}));
    EXPECT_EQ(v.info.modality, "CT");
    EXPECT_EQ(v.info.units, "HU");
}

TEST(RawReader, TakesDimsAndDTypeFromASciVisName) {
    TempDir dir;
    const auto values = ramp16(3 * 2 * 2);
    writeFile(dir / "tiny_3x2x2_int16.raw", encode(values));
    const Volume v = readVolume(dir / "tiny_3x2x2_int16.raw");
    EXPECT_EQ(v.info.dims, (std::array<int64_t, 3>{3, 2, 2}));
    EXPECT_EQ(v.info.dtype, DType::Int16);
    EXPECT_EQ(v.values, asFloats(values));

    // An explicit option overrides the name.
    writeFile(dir / "tiny_3x2x2_uint8.raw", ramp8(12));
    const Volume w = readVolume(dir / "tiny_3x2x2_uint8.raw", rawOptions({2, 2, 3}, DType::Int8));
    EXPECT_EQ(w.info.dims, (std::array<int64_t, 3>{2, 2, 3}));
    EXPECT_EQ(w.info.dtype, DType::Int8);
}

TEST(RawReader, ReadsGzipRaw) {
    TempDir dir;
    const auto values = ramp16(4 * 5 * 6, -3000, 51);
    writeGzip(dir / "vol_4x5x6_int16.raw.gz", encode(values, true));
    RawOptions options;
    options.bigEndian = true;
    const Volume v = readVolume(dir / "vol_4x5x6_int16.raw.gz", options);
    EXPECT_EQ(v.info.format, "raw+gzip");
    EXPECT_EQ(v.values, asFloats(values));

    // The offset counts decompressed bytes; the gzip magic, not the name, says gzip.
    writeGzip(dir / "headed.dat", concat(textBytes("0123456789"), ramp8(60)));
    RawOptions headed = rawOptions({3, 4, 5}, DType::UInt8);
    headed.offsetBytes = 10;
    const Volume h = readVolume(dir / "headed.dat", headed);
    EXPECT_EQ(h.info.format, "raw+gzip");
    EXPECT_EQ(h.values, asFloats(ramp8(60)));
}

TEST(RawReader, ReadsInPiecesAndRewinds) {
    TempDir dir;
    const auto values = ramp8(2 * 2 * 5);
    writeGzip(dir / "r_2x2x5_uint8.raw.gz", values);
    auto source = openRawFamily((dir / "r_2x2x5_uint8.raw.gz").string(), {});
    std::vector<float> all(20);
    source->readPlanes(2, all.data());
    EXPECT_EQ(source->nextPlane(), 2);
    source->readPlanes(0, all.data() + 8);
    source->readPlanes(3, all.data() + 8);
    EXPECT_EQ(all, asFloats(values));
    source->rewind();
    EXPECT_EQ(source->nextPlane(), 0);
    std::vector<float> again(20);
    for (int z = 0; z < 5; ++z) source->readPlanes(1, again.data() + z * 4);
    EXPECT_EQ(again, all);
    EXPECT_VOLCAST_ERROR(source->readPlanes(1, again.data()), ErrorCategory::Internal,
                         "r_2x2x5_uint8.raw.gz");
}

// --- bad headerless input -------------------------------------------------------------------

TEST(RawReader, RejectsATruncatedFile) {
    TempDir dir;
    writeFile(dir / "scan.raw", Bytes(1000));
    EXPECT_VOLCAST_ERROR(
        openRawFamily((dir / "scan.raw").string(), rawOptions({10, 10, 11}, DType::UInt8)),
        ErrorCategory::Input, "scan.raw",
        "file is 1000 bytes but dims 10x10x11 uint8 need 1100 bytes (truncated)");
}

TEST(RawReader, RejectsTrailingBytes) {
    TempDir dir;
    writeFile(dir / "scan.raw", Bytes(1016));
    EXPECT_VOLCAST_ERROR(
        openRawFamily((dir / "scan.raw").string(), rawOptions({10, 10, 10}, DType::UInt8)),
        ErrorCategory::Input, "scan.raw", "has 16 trailing bytes", "option 'offset' 16",
        "option 'dims'", "option 'dtype'");
    RawOptions withOffset = rawOptions({10, 10, 10}, DType::UInt8);
    withOffset.offsetBytes = 32;
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "scan.raw").string(), withOffset),
                         ErrorCategory::Input, "scan.raw", "32-byte offset", "truncated");
}

TEST(RawReader, RejectsAGzipStreamTooShortOrTooLong) {
    TempDir dir;
    writeGzip(dir / "short.raw.gz", ramp8(50));
    auto shortSource =
        openRawFamily((dir / "short.raw.gz").string(), rawOptions({5, 4, 3}, DType::UInt8));
    std::vector<float> out(60);
    EXPECT_VOLCAST_ERROR(shortSource->readPlanes(3, out.data()), ErrorCategory::Input,
                         "short.raw.gz", "truncated", "50", "60");

    writeGzip(dir / "long.raw.gz", ramp8(70));
    auto longSource =
        openRawFamily((dir / "long.raw.gz").string(), rawOptions({5, 4, 3}, DType::UInt8));
    EXPECT_VOLCAST_ERROR(longSource->readPlanes(3, out.data()), ErrorCategory::Input, "long.raw.gz",
                         "oversized", "10 bytes too many");
}

TEST(RawReader, RejectsCorruptGzip) {
    TempDir dir;
    writeGzip(dir / "bad.raw.gz", ramp8(64));
    std::fstream f(dir / "bad.raw.gz", std::ios::in | std::ios::out | std::ios::binary);
    f.seekp(-6, std::ios::end);  // inside the CRC
    f.put('\x55');
    f.put('\x66');
    f.close();
    auto source = openRawFamily((dir / "bad.raw.gz").string(), rawOptions({4, 4, 4}, DType::UInt8));
    std::vector<float> out(64);
    EXPECT_VOLCAST_ERROR(source->readPlanes(4, out.data()), ErrorCategory::Input, "bad.raw.gz",
                         "corrupt gzip data");
}

TEST(RawReader, RejectsMissingOrUnknownInput) {
    TempDir dir;
    EXPECT_VOLCAST_ERROR(
        openRawFamily((dir / "none.raw").string(), rawOptions({2, 2, 2}, DType::UInt8)),
        ErrorCategory::Input, "none.raw", "not found");
    writeFile(dir / "scan.raw", Bytes(8));
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "scan.raw").string(), {}), ErrorCategory::Usage,
                         "scan.raw", "option 'dims'");
    RawOptions dimsOnly;
    dimsOnly.dims = std::array<int64_t, 3>{2, 2, 2};
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "scan.raw").string(), dimsOnly), ErrorCategory::Usage,
                         "scan.raw", "option 'dtype'");
    EXPECT_VOLCAST_ERROR(
        openRawFamily((dir / "scan.raw").string(), rawOptions({2, 2, 0}, DType::UInt8)),
        ErrorCategory::Usage, "scan.raw", "WxHxD");
    EXPECT_VOLCAST_ERROR(
        openRawFamily((dir / "scan.raw").string(), rawOptions({2, 0, 2}, DType::UInt8)),
        ErrorCategory::Input, "scan.raw", "2x0x2");
    EXPECT_VOLCAST_ERROR(
        openRawFamily((dir / "scan.raw").string(),
                      rawOptions({int64_t(1) << 40, int64_t(1) << 40, 2}, DType::UInt8)),
        ErrorCategory::Input, "scan.raw", "overflow");
}

// --- MetaImage ------------------------------------------------------------------------------

TEST(MetaImage, ReadsADetachedRawFile) {
    TempDir dir;
    const auto values = ramp16(3 * 4 * 2);
    writeFile(dir / "vol.raw", encode(values, true));
    writeText(dir / "vol.mhd",
              "ObjectType = Image\n"
              "NDims=3\n"
              "  DimSize   =  3 4 2\n"
              "ElementType = MET_SHORT\n"
              "ElementSpacing = 0.5 0.75 2.5\n"
              "Offset = -10 20.5 3\n"
              "TransformMatrix = 0 1 0 -1 0 0 0 0 1\n"
              "BinaryDataByteOrderMSB = True\n"
              "Modality = MET_MOD_CT\n"
              "ElementDataFile = vol.raw\n");
    const Volume v = readVolume(dir / "vol.mhd");
    EXPECT_EQ(v.info.format, "metaimage");
    EXPECT_EQ(v.info.source, (dir / "vol.mhd").string());
    EXPECT_EQ(v.info.dims, (std::array<int64_t, 3>{3, 4, 2}));
    EXPECT_EQ(v.info.dtype, DType::Int16);
    EXPECT_EQ(v.info.spacingMm, (std::array<double, 3>{0.5, 0.75, 2.5}));
    EXPECT_EQ(v.info.originMm, (std::array<double, 3>{-10, 20.5, 3}));
    // Axis i runs along (0, 1, 0), axis j along (-1, 0, 0): the columns of direction.
    EXPECT_EQ(v.info.direction, (std::array<double, 9>{0, -1, 0, 1, 0, 0, 0, 0, 1}));
    EXPECT_EQ(v.info.modality, "CT");
    EXPECT_EQ(v.info.units, "HU");
    EXPECT_EQ(v.values, asFloats(values));
}

TEST(MetaImage, ReadsAZlibStream) {
    TempDir dir;
    const auto values = ramp16(5 * 4 * 3, 100, -7);
    writeFile(dir / "vol.zraw", zlibCompress(encode(values)));
    writeText(dir / "vol.mhd",
              "NDims = 3\nDimSize = 5 4 3\nElementType = MET_SHORT\nElementSize = 1 1 3\n"
              "CompressedData = True\nElementByteOrderMSB = False\nModality = MET_MOD_MR\n"
              "ElementDataFile = vol.zraw\n");
    const Volume v = readVolume(dir / "vol.mhd");
    EXPECT_EQ(v.info.spacingMm, (std::array<double, 3>{1, 1, 3}));
    EXPECT_EQ(v.info.modality, "MR");
    EXPECT_EQ(v.info.units, "");
    EXPECT_EQ(v.values, asFloats(values));
}

TEST(MetaImage, ReadsLocalData) {
    TempDir dir;
    const auto values = ramp8(4 * 3 * 2, 7);
    const std::string header =
        "NDims = 3\nDimSize = 4 3 2\nElementType = MET_UCHAR\n"
        "ElementDataFile = LOCAL\n";
    writeFile(dir / "vol.mha", concat(textBytes(header), values));
    EXPECT_EQ(readVolume(dir / "vol.mha").values, asFloats(values));

    const std::string zheader =
        "NDims = 3\nDimSize = 4 3 2\nElementType = MET_UCHAR\n"
        "CompressedData = True\nElementDataFile = LOCAL\n";
    writeFile(dir / "zvol.mha", concat(textBytes(zheader), zlibCompress(values)));
    EXPECT_EQ(readVolume(dir / "zvol.mha").values, asFloats(values));
}

TEST(MetaImage, ReadsAListOfSlices) {
    TempDir dir;
    const auto values = ramp16(2 * 2 * 3);
    for (int z = 0; z < 3; ++z) {
        writeFile(dir / ("s" + std::to_string(z) + ".raw"),
                  encode(std::vector<int16_t>(values.begin() + z * 4, values.begin() + z * 4 + 4)));
    }
    writeText(dir / "list.mhd",
              "NDims = 3\nDimSize = 2 2 3\nElementType = MET_SHORT\nElementDataFile = LIST\n"
              "s0.raw\ns1.raw\n\ns2.raw\n");
    EXPECT_EQ(readVolume(dir / "list.mhd").values, asFloats(values));
    writeText(dir / "list2d.mhd",
              "NDims = 3\nDimSize = 2 2 3\nElementType = MET_SHORT\nElementDataFile = LIST 2D\n"
              "s0.raw\ns1.raw\ns2.raw\n");
    EXPECT_EQ(readVolume(dir / "list2d.mhd").values, asFloats(values));
    writeText(dir / "short.mhd",
              "NDims = 3\nDimSize = 2 2 3\nElementType = MET_SHORT\nElementDataFile = LIST\n"
              "s0.raw\ns1.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "short.mhd").string(), {}), ErrorCategory::Input,
                         "short.mhd", "names 2 files", "3");
}

TEST(MetaImage, ReadsAFilePattern) {
    TempDir dir;
    const auto values = ramp8(3 * 2 * 4);
    for (int z = 0; z < 4; ++z) {
        char name[32];
        std::snprintf(name, sizeof(name), "slice%03d.raw", 10 + 2 * z);
        writeFile(dir / name, Bytes(values.begin() + z * 6, values.begin() + z * 6 + 6));
    }
    writeText(dir / "pat.mhd",
              "NDims = 3\nDimSize = 3 2 4\nElementType = MET_UCHAR\n"
              "ElementDataFile = slice%03d.raw 10 16 2\n");
    EXPECT_EQ(readVolume(dir / "pat.mhd").values, asFloats(values));
    writeText(dir / "bad.mhd",
              "NDims = 3\nDimSize = 3 2 4\nElementType = MET_UCHAR\n"
              "ElementDataFile = slice%03d.raw 10 18 2\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "bad.mhd").string(), {}), ErrorCategory::Input,
                         "bad.mhd", "5 files", "4");
}

// Found by tools/fuzz.sh (FuzzRawHeaders timed out): a header claiming a vast number of
// slices named by a pattern built the whole file list before checking any file. Now the first
// missing file stops it; with 2^40 slices the old code would never finish.
TEST(MetaImage, AHugeSliceCountFailsAtTheFirstMissingFile) {
    TempDir dir;
    writeFile(dir / "slice1.raw", Bytes(1, 7));
    writeText(dir / "huge.mhd",
              "NDims = 3\nDimSize = 1 1 1099511627776\nElementType = MET_UCHAR\n"
              "ElementDataFile = slice%d.raw 1 1099511627776 1\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "huge.mhd").string(), {}), ErrorCategory::Input,
                         "slice2.raw", "data file not found", "huge.mhd");
    writeText(dir / "bare.mhd",
              "NDims = 3\nDimSize = 1 1 1099511627776\nElementType = MET_UCHAR\n"
              "ElementDataFile = slice%d.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "bare.mhd").string(), {}), ErrorCategory::Input,
                         "slice2.raw", "data file not found");
}

TEST(Nrrd, AHugeSliceCountFailsAtTheFirstMissingFile) {
    TempDir dir;
    writeFile(dir / "slice1.raw", Bytes(1, 7));
    writeText(dir / "huge.nhdr",
              "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 1 1 1099511627776\nencoding: raw\n"
              "data file: slice%d.raw 1 1099511627776 1\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "huge.nhdr").string(), {}), ErrorCategory::Input,
                         "slice2.raw", "data file not found");
}

TEST(MetaImage, HeaderSizeMinusOneMeansDataAtTheEnd) {
    TempDir dir;
    const auto values = ramp16(2 * 3 * 2);
    writeFile(dir / "vol.dat", concat(textBytes("some 21-byte preamble"), encode(values)));
    writeText(dir / "vol.mhd",
              "NDims = 3\nDimSize = 2 3 2\nElementType = MET_SHORT\n"
              "HeaderSize = -1\nElementDataFile = vol.dat\n");
    EXPECT_EQ(readVolume(dir / "vol.mhd").values, asFloats(values));
    writeText(dir / "skip.mhd",
              "NDims = 3\nDimSize = 2 3 2\nElementType = MET_SHORT\n"
              "HeaderSize = 21\nElementDataFile = vol.dat\n");
    EXPECT_EQ(readVolume(dir / "skip.mhd").values, asFloats(values));
}

TEST(MetaImage, ReadsATwoDimensionalImageAsOneSlice) {
    TempDir dir;
    writeFile(dir / "img.raw", encode(std::vector<float>{1.5f, -2, 3, 4, 5, 6}));
    writeText(dir / "img.mhd",
              "NDims = 2\nDimSize = 3 2\nElementType = MET_FLOAT\n"
              "ElementSpacing = 0.25 0.5\nElementDataFile = img.raw\n");
    const Volume v = readVolume(dir / "img.mhd");
    EXPECT_EQ(v.info.dims, (std::array<int64_t, 3>{3, 2, 1}));
    EXPECT_EQ(v.info.spacingMm, (std::array<double, 3>{0.25, 0.5, 1}));
    EXPECT_EQ(v.values, (std::vector<float>{1.5f, -2, 3, 4, 5, 6}));
}

TEST(MetaImage, RejectsBadHeaders) {
    TempDir dir;
    writeFile(dir / "vol.raw", Bytes(24));
    const std::string base = "NDims = 3\nDimSize = 2 3 4\n";
    writeText(dir / "rgb.mhd", base +
                                   "ElementType = MET_UCHAR\nElementNumberOfChannels = 3\n"
                                   "ElementDataFile = vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "rgb.mhd").string(), {}), ErrorCategory::Input,
                         "rgb.mhd", "ElementNumberOfChannels", "channels");
    writeText(dir / "type.mhd", base + "ElementType = MET_LONG_LONG\nElementDataFile = vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "type.mhd").string(), {}), ErrorCategory::Input,
                         "type.mhd", "ElementType", "unknown dtype 'MET_LONG_LONG'");
    writeText(dir / "missing.mhd", base + "ElementType = MET_UCHAR\nElementDataFile = gone.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "missing.mhd").string(), {}), ErrorCategory::Input,
                         "gone.raw", "not found", "missing.mhd");
    writeText(dir / "nofile.mhd", base + "ElementType = MET_UCHAR\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "nofile.mhd").string(), {}), ErrorCategory::Input,
                         "nofile.mhd", "ElementDataFile");
    writeText(dir / "zero.mhd",
              "NDims = 3\nDimSize = 2 0 4\nElementType = MET_UCHAR\n"
              "ElementDataFile = vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "zero.mhd").string(), {}), ErrorCategory::Input,
                         "zero.mhd", "2x0x4");
    writeText(dir / "big.mhd", base + "ElementType = MET_SHORT\nElementDataFile = vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "big.mhd").string(), {}), ErrorCategory::Input,
                         "vol.raw", "truncated");
    writeText(dir / "small.mhd",
              "NDims = 3\nDimSize = 2 3 2\nElementType = MET_UCHAR\n"
              "ElementDataFile = vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "small.mhd").string(), {}), ErrorCategory::Input,
                         "vol.raw", "has 12 trailing bytes", "HeaderSize");
    writeText(dir / "four.mhd",
              "NDims = 4\nDimSize = 2 3 4 1\nElementType = MET_UCHAR\n"
              "ElementDataFile = vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "four.mhd").string(), {}), ErrorCategory::Input,
                         "four.mhd", "NDims");
    writeText(dir / "ascii.mhd", base +
                                     "ElementType = MET_UCHAR\nBinaryData = False\n"
                                     "ElementDataFile = vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "ascii.mhd").string(), {}), ErrorCategory::Input,
                         "ascii.mhd", "BinaryData");
}

TEST(MetaImage, RejectsACompressedStreamTooShortTooLongOrCorrupt) {
    TempDir dir;
    const std::string header =
        "NDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\n"
        "CompressedData = True\nElementDataFile = vol.zraw\n";
    writeText(dir / "vol.mhd", header);
    std::vector<float> out(64);

    writeFile(dir / "vol.zraw", zlibCompress(ramp8(60)));
    auto shortSource = openRawFamily((dir / "vol.mhd").string(), {});
    EXPECT_VOLCAST_ERROR(shortSource->readPlanes(4, out.data()), ErrorCategory::Input, "vol.zraw",
                         "truncated", "60", "64");

    writeFile(dir / "vol.zraw", zlibCompress(ramp8(100)));
    auto longSource = openRawFamily((dir / "vol.mhd").string(), {});
    EXPECT_VOLCAST_ERROR(longSource->readPlanes(4, out.data()), ErrorCategory::Input, "vol.zraw",
                         "oversized", "36 bytes too many");

    Bytes cut = zlibCompress(ramp8(64));
    cut.resize(cut.size() / 2);
    writeFile(dir / "vol.zraw", cut);
    auto cutSource = openRawFamily((dir / "vol.mhd").string(), {});
    EXPECT_VOLCAST_ERROR(cutSource->readPlanes(4, out.data()), ErrorCategory::Input, "vol.zraw",
                         "truncated");

    Bytes corrupt = zlibCompress(ramp8(64));
    for (size_t i = 2; i < corrupt.size(); ++i) corrupt[i] ^= 0xa5;
    writeFile(dir / "vol.zraw", corrupt);
    auto corruptSource = openRawFamily((dir / "vol.mhd").string(), {});
    EXPECT_VOLCAST_ERROR(corruptSource->readPlanes(4, out.data()), ErrorCategory::Input, "vol.zraw",
                         "corrupt zlib data");
}

// --- NRRD -----------------------------------------------------------------------------------

TEST(Nrrd, ReadsADetachedRawFile) {
    TempDir dir;
    const auto values = ramp16(3 * 2 * 2);
    writeFile(dir / "vol.raw", encode(values, true));
    writeText(dir / "vol.nhdr",
              "NRRD0004\n# a comment\ntype: short\ndimension: 3\nsizes: 3 2 2\n"
              "spacings: 0.5 0.5 1.25\nendian: big\nencoding: raw\nspace: left-posterior-superior\n"
              "creator:=hand\ndata file: ./vol.raw\n");
    const Volume v = readVolume(dir / "vol.nhdr");
    EXPECT_EQ(v.info.format, "nrrd");
    EXPECT_EQ(v.info.dims, (std::array<int64_t, 3>{3, 2, 2}));
    EXPECT_EQ(v.info.spacingMm, (std::array<double, 3>{0.5, 0.5, 1.25}));
    EXPECT_EQ(v.values, asFloats(values));
}

TEST(Nrrd, ReadsGzipAndAttachedData) {
    TempDir dir;
    const auto values = ramp16(4 * 3 * 2, 5, 300);
    writeGzip(dir / "vol.raw.gz", encode(values));
    writeText(dir / "gz.nhdr",
              "NRRD0005\ntype: int16\ndimension: 3\nsizes: 4 3 2\n"
              "endian: little\nencoding: gzip\ndatafile: vol.raw.gz\n");
    EXPECT_EQ(readVolume(dir / "gz.nhdr").values, asFloats(values));

    const std::string header =
        "NRRD0004\ntype: int16\ndimension: 3\nsizes: 4 3 2\n"
        "endian: little\nencoding: raw\n\n";
    writeFile(dir / "attached.nrrd", concat(textBytes(header), encode(values)));
    EXPECT_EQ(readVolume(dir / "attached.nrrd").values, asFloats(values));

    // An attached gzip stream; byte skip counts decompressed bytes.
    TempDir scratch;
    writeGzip(scratch / "data.gz", concat(textBytes("xyz"), encode(values)));
    std::ifstream gz(scratch / "data.gz", std::ios::binary);
    const Bytes stream((std::istreambuf_iterator<char>(gz)), std::istreambuf_iterator<char>());
    const std::string gzHeader =
        "NRRD0004\ntype: int16\ndimension: 3\nsizes: 4 3 2\n"
        "endian: little\nencoding: gz\nbyte skip: 3\n\n";
    writeFile(dir / "attached-gz.nrrd", concat(textBytes(gzHeader), stream));
    EXPECT_EQ(readVolume(dir / "attached-gz.nrrd").values, asFloats(values));
}

TEST(Nrrd, ReadsSpaceDirectionsAndOrigin) {
    TempDir dir;
    writeFile(dir / "vol.raw", ramp8(2 * 2 * 2));
    writeText(dir / "vol.nhdr",
              "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
              "space: RAS\nspace directions: (0,2,0) (-3, 0, 0) (0,0,0.5)\n"
              "space origin: (1.5,-2,10)\ndata file: vol.raw\n");
    const Volume v = readVolume(dir / "vol.nhdr");
    EXPECT_EQ(v.info.spacingMm, (std::array<double, 3>{2, 3, 0.5}));
    EXPECT_EQ(v.info.direction, (std::array<double, 9>{0, -1, 0, 1, 0, 0, 0, 0, 1}));
    EXPECT_EQ(v.info.originMm, (std::array<double, 3>{1.5, -2, 10}));
    EXPECT_EQ(v.values, asFloats(ramp8(8)));
}

TEST(Nrrd, ReadsFourDimensionsWithAScalarFirstAxisAndTwoDimensions) {
    TempDir dir;
    writeFile(dir / "vol.raw", ramp8(2 * 3 * 2));
    writeText(dir / "four.nhdr",
              "NRRD0004\ntype: uint8\ndimension: 4\nsizes: 1 2 3 2\nencoding: raw\n"
              "space directions: none (1,0,0) (0,1,0) (0,0,4)\ndata file: vol.raw\n");
    const Volume v = readVolume(dir / "four.nhdr");
    EXPECT_EQ(v.info.dims, (std::array<int64_t, 3>{2, 3, 2}));
    EXPECT_EQ(v.info.spacingMm, (std::array<double, 3>{1, 1, 4}));
    EXPECT_EQ(v.values, asFloats(ramp8(12)));

    writeText(dir / "two.nhdr",
              "NRRD0001\ntype: uint8\ndimension: 2\nsizes: 4 3\n"
              "spacings: 0.5 NaN\nencoding: raw\ndata file: vol.raw\n");
    const Volume w = readVolume(dir / "two.nhdr");
    EXPECT_EQ(w.info.dims, (std::array<int64_t, 3>{4, 3, 1}));
    EXPECT_EQ(w.info.spacingMm, (std::array<double, 3>{0.5, 1, 1}));
}

TEST(Nrrd, ReadsFilePatternsAndLists) {
    TempDir dir;
    const auto values = ramp16(2 * 2 * 3, 1000, -999);
    for (int z = 0; z < 3; ++z) {
        writeFile(dir / ("part." + std::to_string(3 - z)),
                  encode(std::vector<int16_t>(values.begin() + z * 4, values.begin() + z * 4 + 4)));
    }
    writeText(dir / "pat.nhdr",
              "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 3\n"
              "endian: little\nencoding: raw\ndata file: part.%d 3 1 -1\n");
    EXPECT_EQ(readVolume(dir / "pat.nhdr").values, asFloats(values));
    writeText(dir / "sub.nhdr",
              "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 3\n"
              "endian: little\nencoding: raw\ndata file: part.%d 3 1 -1 2\n");
    EXPECT_EQ(readVolume(dir / "sub.nhdr").values, asFloats(values));
    writeText(dir / "list.nhdr",
              "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 3\n"
              "endian: little\nencoding: raw\ndata file: LIST\n"
              "part.3\npart.2\npart.1\n");
    EXPECT_EQ(readVolume(dir / "list.nhdr").values, asFloats(values));

    writeText(dir / "whole.nhdr",
              "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 3\n"
              "endian: little\nencoding: raw\ndata file: part.%d 1 3 1 3\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "whole.nhdr").string(), {}), ErrorCategory::Input,
                         "whole.nhdr", "subdim 3", "not supported");
    writeText(dir / "count.nhdr",
              "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 3\n"
              "endian: little\nencoding: raw\ndata file: part.%d 1 4 1\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "count.nhdr").string(), {}), ErrorCategory::Input,
                         "count.nhdr", "4 files", "3");
}

TEST(Nrrd, HandlesByteAndLineSkips) {
    TempDir dir;
    const auto values = ramp8(2 * 2 * 2, 40);
    writeFile(dir / "tail.raw", concat(textBytes("junk before"), values));
    writeText(dir / "tail.nhdr",
              "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\n"
              "encoding: raw\nbyte skip: -1\ndata file: tail.raw\n");
    EXPECT_EQ(readVolume(dir / "tail.nhdr").values, asFloats(values));
    writeFile(dir / "lines.raw", concat(textBytes("P5\n2 4\n255\nab"), values));
    writeText(dir / "lines.nhdr",
              "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\n"
              "encoding: raw\nline skip: 3\nbyte skip: 2\n"
              "data file: lines.raw\n");
    EXPECT_EQ(readVolume(dir / "lines.nhdr").values, asFloats(values));
}

TEST(Nrrd, RejectsBadHeaders) {
    TempDir dir;
    writeFile(dir / "vol.raw", Bytes(8));
    const std::string base = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 2\n";
    writeText(dir / "bz.nhdr", base + "encoding: bzip2\ndata file: vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "bz.nhdr").string(), {}), ErrorCategory::Input,
                         "bz.nhdr", "bzip2", "unsupported encoding");
    writeText(dir / "none.nhdr",
              base + "encoding: raw\nspace directions: (1,0,0) none (0,0,1)\ndata file: vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "none.nhdr").string(), {}), ErrorCategory::Input,
                         "none.nhdr", "none", "non-spatial");
    writeText(dir / "gone.nhdr", base + "encoding: raw\ndata file: gone.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "gone.nhdr").string(), {}), ErrorCategory::Input,
                         "gone.raw", "not found");
    writeText(dir / "type.nhdr",
              "NRRD0004\ntype: longlong\ndimension: 3\nsizes: 2 2 2\n"
              "encoding: raw\ndata file: vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "type.nhdr").string(), {}), ErrorCategory::Input,
                         "type.nhdr", "unknown dtype 'longlong'");
    writeText(dir / "endian.nhdr",
              "NRRD0004\ntype: short\ndimension: 3\nsizes: 2 2 1\n"
              "encoding: raw\ndata file: vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "endian.nhdr").string(), {}), ErrorCategory::Input,
                         "endian.nhdr", "endian");
    writeText(dir / "rgb.nhdr",
              "NRRD0004\ntype: uchar\ndimension: 4\nsizes: 3 2 2 2\n"
              "encoding: raw\ndata file: vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "rgb.nhdr").string(), {}), ErrorCategory::Input,
                         "rgb.nhdr", "not supported");
    writeText(dir / "plain.nhdr", base + "encoding: gzip\ndata file: vol.raw\n");
    auto plain = openRawFamily((dir / "plain.nhdr").string(), {});
    std::vector<float> out(8);
    EXPECT_VOLCAST_ERROR(plain->readPlanes(2, out.data()), ErrorCategory::Input, "vol.raw",
                         "not gzip data");
    writeText(dir / "magic.nhdr", "NRRD\ntype: uchar\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "magic.nhdr").string(), {}), ErrorCategory::Input,
                         "magic.nhdr", "NRRD000N");
    writeText(dir / "size.nhdr",
              "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 2 3\n"
              "encoding: raw\ndata file: vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "size.nhdr").string(), {}), ErrorCategory::Input,
                         "vol.raw", "file is 8 bytes", "truncated");
    writeText(dir / "zero.nhdr",
              "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2 0 3\n"
              "encoding: raw\ndata file: vol.raw\n");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "zero.nhdr").string(), {}), ErrorCategory::Input,
                         "zero.nhdr", "2x0x3");
}

// --- slice stacks ---------------------------------------------------------------------------

TEST(SliceStack, FindsTheRunOfFiles) {
    TempDir dir;
    const auto values = ramp16(3 * 2 * 4, -50, 9);
    for (int z = 0; z < 4; ++z) {
        char name[32];
        std::snprintf(name, sizeof(name), "img%03d.raw", z);
        writeFile(dir / name,
                  encode(std::vector<int16_t>(values.begin() + z * 6, values.begin() + z * 6 + 6)));
    }
    writeFile(dir / "img005.raw", Bytes(12));  // after a gap: not part of the run
    const auto pattern = dir / "img%03d.raw";
    const Volume v = readVolume(pattern, rawOptions({3, 2, 0}, DType::Int16));
    EXPECT_EQ(v.info.format, "slices");
    EXPECT_EQ(v.info.source, pattern.string());
    EXPECT_EQ(v.info.dims, (std::array<int64_t, 3>{3, 2, 4}));
    EXPECT_EQ(v.values, asFloats(values));

    RawOptions range = rawOptions({3, 2, 0}, DType::Int16);
    range.sliceRange = std::pair<int64_t, int64_t>{1, 2};
    const Volume r = readVolume(pattern, range);
    EXPECT_EQ(r.info.dims[2], 2);
    EXPECT_EQ(r.values, asFloats(std::vector<int16_t>(values.begin() + 6, values.begin() + 18)));

    const Volume d = readVolume(pattern, rawOptions({3, 2, 3}, DType::Int16));
    EXPECT_EQ(d.values, asFloats(std::vector<int16_t>(values.begin(), values.begin() + 18)));
}

TEST(SliceStack, StartsAtOneWhenThereIsNoZero) {
    TempDir dir;
    for (int z = 1; z <= 3; ++z) writeFile(dir / ("q." + std::to_string(z)), Bytes(4, uint8_t(z)));
    const Volume v = readVolume(dir / "q.%d", rawOptions({2, 2, 0}, DType::UInt8));
    EXPECT_EQ(v.info.dims[2], 3);
    EXPECT_EQ(v.values, (std::vector<float>{1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3, 3}));
}

TEST(SliceStack, RejectsBadSlices) {
    TempDir dir;
    for (int z = 0; z < 3; ++z) writeFile(dir / ("s" + std::to_string(z)), Bytes(z == 1 ? 5 : 4));
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "s%d").string(), rawOptions({2, 2, 0}, DType::UInt8)),
                         ErrorCategory::Input, "s1", "file is 5 bytes", "has 1 trailing bytes");
    for (int z = 0; z < 3; ++z) writeFile(dir / ("g" + std::to_string(z)), Bytes(4));
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "g%d").string(), rawOptions({2, 2, 5}, DType::UInt8)),
                         ErrorCategory::Input, "g3", "not found");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "t%d").string(), rawOptions({2, 2, 0}, DType::UInt8)),
                         ErrorCategory::Input, "t%d", "no slice files", "t0", "t1");
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "s%d").string(), {}), ErrorCategory::Usage, "s%d",
                         "option 'dims'");
    // A vast range or depth stops at the first missing file, before a list of them is built.
    RawOptions vast = rawOptions({2, 2, 0}, DType::UInt8);
    vast.sliceRange = std::pair<int64_t, int64_t>{0, (int64_t(1) << 40) - 1};
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "g%d").string(), vast), ErrorCategory::Input, "g3",
                         "data file not found (named by");
    EXPECT_VOLCAST_ERROR(
        openRawFamily((dir / "g%d").string(), rawOptions({2, 2, int64_t(1) << 40}, DType::UInt8)),
        ErrorCategory::Input, "g3", "data file not found");
    RawOptions bad = rawOptions({2, 2, 0}, DType::UInt8);
    bad.sliceRange = std::pair<int64_t, int64_t>{2, 1};
    EXPECT_VOLCAST_ERROR(openRawFamily((dir / "s%d").string(), bad), ErrorCategory::Usage,
                         "option 'slice-range'");
    EXPECT_VOLCAST_ERROR(
        openRawFamily((dir / "s%d_%d").string(), rawOptions({2, 2, 0}, DType::UInt8)),
        ErrorCategory::Input, "exactly one integer conversion");
}

// --- real data ------------------------------------------------------------------------------

struct Stats {
    float min = std::numeric_limits<float>::max();
    float max = std::numeric_limits<float>::lowest();
    double sum = 0;
};

/// Streams the whole volume plane by plane (as the pipeline does).
Stats statsOf(VolumeSource& source) {
    const auto& d = source.info().dims;
    std::vector<float> plane(size_t(d[0] * d[1]));
    Stats s;
    for (int64_t z = 0; z < d[2]; ++z) {
        source.readPlanes(1, plane.data());
        for (float v : plane) {
            s.min = std::min(s.min, v);
            s.max = std::max(s.max, v);
            s.sum += v;
        }
    }
    return s;
}

TEST(RawRealData, HeadMrMetaImage) {
    VOLCAST_REQUIRE_DATA("raw_mr_head_vtk");
    auto source =
        openRawFamily((test::dataDir() / "raw_mr_head_vtk" / "HeadMRVolume.mhd").string(), {});
    EXPECT_EQ(source->info().dims, (std::array<int64_t, 3>{48, 62, 42}));
    EXPECT_EQ(source->info().spacingMm, (std::array<double, 3>{4, 4, 4}));
    EXPECT_EQ(source->info().dtype, DType::UInt8);
    const Stats s = statsOf(*source);
    EXPECT_EQ(s.min, 0);
    EXPECT_EQ(s.max, 255);
    EXPECT_EQ(s.sum, 3058332);
}

TEST(RawRealData, FrogTissueZlibMetaImage) {
    VOLCAST_REQUIRE_DATA("raw_frogtissue_labels_vtk");
    auto source = openRawFamily(
        (test::dataDir() / "raw_frogtissue_labels_vtk" / "frogtissue.mhd").string(), {});
    EXPECT_EQ(source->info().dims, (std::array<int64_t, 3>{500, 470, 136}));
    EXPECT_EQ(source->info().spacingMm, (std::array<double, 3>{1, 1, 1.5}));
    const Stats s = statsOf(*source);
    EXPECT_EQ(s.min, 0);
    EXPECT_EQ(s.max, 29);
    EXPECT_EQ(s.sum, 12279472);
}

TEST(RawRealData, HeadSqNrrdAndSliceStack) {
    VOLCAST_REQUIRE_DATA("raw_ct_headsq_vtk");
    const auto folder = test::dataDir() / "raw_ct_headsq_vtk" / "headsq";
    auto nrrd = openRawFamily((folder / "quarter.nhdr").string(), {});
    EXPECT_EQ(nrrd->info().dims, (std::array<int64_t, 3>{64, 64, 93}));
    EXPECT_EQ(nrrd->info().spacingMm, (std::array<double, 3>{3.2, 3.2, 1.5}));
    EXPECT_EQ(nrrd->info().dtype, DType::Int16);
    const Stats a = statsOf(*nrrd);
    EXPECT_EQ(a.min, 0);
    EXPECT_EQ(a.max, 3926);
    EXPECT_EQ(a.sum, 193392317);

    RawOptions options = rawOptions({64, 64, 0}, DType::UInt16);
    options.bigEndian = false;
    auto slices = openRawFamily((folder / "quarter.%d").string(), options);
    EXPECT_EQ(slices->info().dims, (std::array<int64_t, 3>{64, 64, 93}));
    EXPECT_EQ(slices->info().format, "slices");
    const Stats b = statsOf(*slices);
    EXPECT_EQ(b.min, 0);
    EXPECT_EQ(b.max, 3926);
    EXPECT_EQ(b.sum, 193392317);
}

TEST(RawRealData, LidcChestGzipRaw) {
    VOLCAST_REQUIRE_DATA("raw_ct_chest_lidc2_vtkjs");
    const auto path = test::dataDir() / "raw_ct_chest_lidc2_vtkjs" / "LIDC2.vti" / "data" /
                      "b1ad142a1ebc80f957fcdc329e876d51.gz";
    auto source = openRawFamily(path.string(), rawOptions({256, 256, 133}, DType::UInt8));
    EXPECT_EQ(source->info().format, "raw+gzip");
    const Stats s = statsOf(*source);
    EXPECT_EQ(s.min, 0);
    EXPECT_EQ(s.max, 255);
    EXPECT_EQ(s.sum, 61489178);
    source->rewind();
    const Stats again = statsOf(*source);
    EXPECT_EQ(again.sum, s.sum);
}

TEST(Nrrd, ACompressedFileTooSmallForItsHeaderIsRefusedBeforeAPlaneIsAllocated) {
    // 65536^2 doubles (32 GiB a plane) claimed by 40 bytes of gzip: deflate's 1032:1 bound
    // refuses it before the reader allocates a plane.
    TempDir dir;
    std::ofstream(dir / "bomb.nrrd", std::ios::binary)
        << "NRRD0004\ntype: double\ndimension: 3\nsizes: 65536 65536 1\nendian: little\n"
        << "encoding: gzip\n\n"
        << std::string(40, '\x1f');
    try {
        openRawFamily((dir / "bomb.nrrd").string(), RawOptions{});
        FAIL() << "a 32 GiB plane was accepted from 40 compressed bytes";
    } catch (const Error& e) {
        EXPECT_EQ(e.category(), ErrorCategory::Input);
        EXPECT_THAT(e.message(), testing::HasSubstr("compressed bytes cannot hold"));
        EXPECT_THAT(e.message(), testing::HasSubstr("bomb.nrrd"));
    }
}

}  // namespace
}  // namespace volcast
