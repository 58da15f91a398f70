// TIFF input: files written here with libtiff (every sample type, strips and tiles, several
// compressions, both byte orders, BigTIFF, OME-XML and ImageJ calibration), read back through
// openInput() and the binary; damaged and odd files give errors that name them.
#include "TestSupport.h"
#include "converters/OpenInput.h"
#include "converters/tiff/TiffMetadata.h"
#include "store/StoreReader.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <tiffio.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <random>

namespace volcast {
namespace {

namespace fs = std::filesystem;
using test::CommandResult;
using test::q;
using test::volcastCommand;
using ::testing::HasSubstr;

struct TiffWriteOptions {
    bool bigTiff = false, bigEndian = false, tiled = false;
    uint16_t compression = COMPRESSION_NONE;
    std::string description;
    float xResolution = 0, yResolution = 0;
    uint16_t samplesPerPixel = 1;
};

/// Writes @p planes (each w * h values of T, x fastest) as the pages of one TIFF file.
template <typename T>
void writeTiff(const fs::path& path, uint32_t w, uint32_t h,
               const std::vector<std::vector<T>>& planes, const TiffWriteOptions& o = {}) {
    std::string mode = "w";
    if (o.bigTiff) mode += "8";
    mode += o.bigEndian ? "b" : "l";
    TIFF* t = TIFFOpen(path.c_str(), mode.c_str());
    ASSERT_NE(t, nullptr) << path;
    const uint16_t format = std::is_floating_point_v<T> ? SAMPLEFORMAT_IEEEFP
                            : std::is_signed_v<T>       ? SAMPLEFORMAT_INT
                                                        : SAMPLEFORMAT_UINT;
    for (const auto& plane : planes) {
        TIFFSetField(t, TIFFTAG_IMAGEWIDTH, w);
        TIFFSetField(t, TIFFTAG_IMAGELENGTH, h);
        TIFFSetField(t, TIFFTAG_BITSPERSAMPLE, uint16_t(8 * sizeof(T)));
        TIFFSetField(t, TIFFTAG_SAMPLESPERPIXEL, o.samplesPerPixel);
        TIFFSetField(t, TIFFTAG_SAMPLEFORMAT, format);
        TIFFSetField(t, TIFFTAG_PHOTOMETRIC,
                     o.samplesPerPixel == 3 ? PHOTOMETRIC_RGB : PHOTOMETRIC_MINISBLACK);
        TIFFSetField(t, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
        TIFFSetField(t, TIFFTAG_COMPRESSION, o.compression);
        if (planes.size() > 1) TIFFSetField(t, TIFFTAG_SUBFILETYPE, FILETYPE_PAGE);
        if (!o.description.empty())
            TIFFSetField(t, TIFFTAG_IMAGEDESCRIPTION, o.description.c_str());
        if (o.xResolution > 0) {
            TIFFSetField(t, TIFFTAG_XRESOLUTION, o.xResolution);
            TIFFSetField(t, TIFFTAG_YRESOLUTION, o.yResolution);
            TIFFSetField(t, TIFFTAG_RESOLUTIONUNIT, RESUNIT_NONE);
        }
        const size_t spp = o.samplesPerPixel;
        std::vector<T> px(plane.size() * spp);
        for (size_t i = 0; i < px.size(); ++i) px[i] = plane[i / spp];
        if (o.tiled) {
            TIFFSetField(t, TIFFTAG_TILEWIDTH, 16u);
            TIFFSetField(t, TIFFTAG_TILELENGTH, 16u);
            std::vector<T> tile(16 * 16 * spp);
            for (uint32_t y0 = 0; y0 < h; y0 += 16)
                for (uint32_t x0 = 0; x0 < w; x0 += 16) {
                    std::fill(tile.begin(), tile.end(), T(0));
                    for (uint32_t y = y0; y < std::min(h, y0 + 16); ++y)
                        for (uint32_t x = x0; x < std::min(w, x0 + 16); ++x)
                            for (size_t s = 0; s < spp; ++s)
                                tile[((y - y0) * 16 + (x - x0)) * spp + s] =
                                    px[(size_t(y) * w + x) * spp + s];
                    ASSERT_GE(TIFFWriteTile(t, tile.data(), x0, y0, 0, 0), 0);
                }
        } else {
            TIFFSetField(t, TIFFTAG_ROWSPERSTRIP, 3u);  // several strips, the last one short
            for (uint32_t y = 0; y < h; ++y)
                ASSERT_EQ(TIFFWriteScanline(t, px.data() + size_t(y) * w * spp, y, 0), 1);
        }
        ASSERT_TRUE(TIFFWriteDirectory(t));
    }
    TIFFClose(t);
}

/// A w x h x d volume of T: a ramp with a sign change and, for floats, fractions.
template <typename T>
std::vector<std::vector<T>> ramp(uint32_t w, uint32_t h, uint32_t d) {
    std::vector<std::vector<T>> planes(d, std::vector<T>(size_t(w) * h));
    for (uint32_t z = 0; z < d; ++z)
        for (size_t i = 0; i < planes[z].size(); ++i) {
            double v = double(i) * 3 + z * 1000.0 - (std::is_signed_v<T> ? 700 : 0);
            if constexpr (std::is_floating_point_v<T>) v = v * 0.25 + 0.125;
            const double lo = double(std::numeric_limits<T>::lowest());
            const double hi = double(std::numeric_limits<T>::max());
            planes[z][i] = T(std::clamp(v, lo, hi));
        }
    return planes;
}

template <typename T>
std::vector<float> asFloats(const std::vector<std::vector<T>>& planes) {
    std::vector<float> out;
    for (const auto& p : planes)
        for (T v : p) out.push_back(float(v));
    return out;
}

std::unique_ptr<VolumeSource> open(const std::vector<std::string>& inputs, RawOptions raw = {}) {
    InputOptions o;
    o.raw = raw;
    EXPECT_EQ(inputKind(inputs, raw), InputKind::Tiff);
    return openInput(inputs, o);
}

template <typename T>
void expectRoundTrip(const fs::path& path, const TiffWriteOptions& o, DType type) {
    SCOPED_TRACE(path.filename().string());
    const auto planes = ramp<T>(37, 21, 4);  // not a multiple of the 16 x 16 tiles
    writeTiff(path, 37, 21, planes, o);
    auto src = open({path.string()});
    EXPECT_EQ(src->info().dims, (std::array<int64_t, 3>{37, 21, 4}));
    EXPECT_EQ(src->info().dtype, type);
    EXPECT_EQ(src->info().format, "tiff");
    EXPECT_EQ(test::readAllPlanes(*src), asFloats(planes));
}

TEST(Tiff, EverySampleTypeLayoutAndCompressionReadsBackExactly) {
    test::TempDir dir;
    expectRoundTrip<uint8_t>(dir / "u8.tif", {}, DType::UInt8);
    expectRoundTrip<int8_t>(dir / "i8.tif", {}, DType::Int8);
    expectRoundTrip<uint16_t>(dir / "u16.tif", {}, DType::UInt16);
    expectRoundTrip<int16_t>(dir / "i16.tif", {}, DType::Int16);
    expectRoundTrip<uint32_t>(dir / "u32.tif", {}, DType::UInt32);
    expectRoundTrip<int32_t>(dir / "i32.tif", {}, DType::Int32);
    expectRoundTrip<float>(dir / "f32.tif", {}, DType::Float32);
    expectRoundTrip<double>(dir / "f64.tif", {}, DType::Float64);
    TiffWriteOptions o;
    o.tiled = true;
    expectRoundTrip<uint16_t>(dir / "tiled.tif", o, DType::UInt16);
    o.compression = COMPRESSION_ADOBE_DEFLATE;
    expectRoundTrip<int16_t>(dir / "tiled-deflate.tif", o, DType::Int16);
    o = {};
    o.compression = COMPRESSION_LZW;
    o.bigEndian = true;
    expectRoundTrip<uint16_t>(dir / "lzw-big-endian.tif", o, DType::UInt16);
    o = {};
    o.bigTiff = true;
    o.compression = COMPRESSION_PACKBITS;
    expectRoundTrip<float>(dir / "bigtiff.tif", o, DType::Float32);
}

TEST(Tiff, FoldersFileListsAndPatternsStackSlicesInNaturalOrder) {
    test::TempDir dir;
    fs::create_directory(dir / "stack");
    std::vector<std::string> files;
    for (int i = 1; i <= 12; ++i) {  // unpadded: slice_10 sorts after slice_9
        const fs::path p = dir / "stack" / ("slice_" + std::to_string(i) + ".tif");
        writeTiff<uint16_t>(p, 5, 4, {std::vector<uint16_t>(20, uint16_t(i))});
        files.push_back(p.string());
    }
    test::writeBytes(dir / "stack" / "notes.txt", "acquired on the light-sheet\n");
    auto zOrder = [](VolumeSource& src) {
        std::vector<float> firstVoxels;
        const auto v = test::readAllPlanes(src);
        for (size_t z = 0; z < 12; ++z) firstVoxels.push_back(v[z * 20]);
        return firstVoxels;
    };
    std::vector<float> expected;
    for (int i = 1; i <= 12; ++i) expected.push_back(float(i));

    EXPECT_EQ(zOrder(*open({(dir / "stack").string()})), expected);
    std::mt19937 rng(3);
    std::shuffle(files.begin(), files.end(), rng);  // a shell glob's order, or any other
    EXPECT_EQ(zOrder(*open(files)), expected);
    EXPECT_EQ(zOrder(*open({(dir / "stack" / "slice_%d.tif").string()})), expected);

    RawOptions range;
    range.sliceRange = {{3, 5}};
    auto part = open({(dir / "stack" / "slice_%d.tif").string()}, range);
    EXPECT_EQ(part->info().dims[2], 3);
    EXPECT_EQ(test::readAllPlanes(*part)[0], 3.0f);
    range.sliceRange = {{11, 13}};
    EXPECT_THAT(test::errorOf([&] { open({(dir / "stack" / "slice_%d.tif").string()}, range); }),
                HasSubstr("slice_13.tif: slice file not found"));
}

TEST(Tiff, OmeXmlAndImageJCalibrationGiveTheSpacingInMillimetres) {
    test::TempDir dir;
    const auto planes = ramp<uint16_t>(8, 6, 3);
    TiffWriteOptions ome;
    ome.description =
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?><OME xmlns=\"http://www.openmicroscopy.org/"
        "Schemas/OME/2016-06\"><Image ID=\"Image:0\"><Pixels DimensionOrder=\"XYZCT\" "
        "ID=\"Pixels:0\" PhysicalSizeX=\"0.65\" PhysicalSizeXUnit=\"\xc2\xb5m\" "
        "PhysicalSizeY=\"0.65\" PhysicalSizeZ=\"2000\" PhysicalSizeZUnit=\"nm\" SizeC=\"1\" "
        "SizeT=\"1\" SizeX=\"8\" SizeY=\"6\" SizeZ=\"3\" Type=\"uint16\"></Pixels></Image></OME>";
    writeTiff(dir / "ome.tif", 8, 6, planes, ome);
    auto s = open({(dir / "ome.tif").string()})->info().spacingMm;
    EXPECT_NEAR(s[0], 0.65e-3, 1e-12);
    EXPECT_NEAR(s[1], 0.65e-3, 1e-12);  // OME's default unit: micrometres
    EXPECT_NEAR(s[2], 2e-3, 1e-12);

    TiffWriteOptions ij;
    ij.description = "ImageJ=1.54f\nimages=3\nslices=3\nunit=micron\nspacing=2.5\nloop=false\n";
    ij.xResolution = ij.yResolution = 4;  // pixels per micron
    writeTiff(dir / "imagej.tif", 8, 6, planes, ij);
    s = open({(dir / "imagej.tif").string()})->info().spacingMm;
    EXPECT_NEAR(s[0], 0.25e-3, 1e-9);
    EXPECT_NEAR(s[1], 0.25e-3, 1e-9);
    EXPECT_NEAR(s[2], 2.5e-3, 1e-12);

    writeTiff(dir / "plain.tif", 8, 6, planes);  // states nothing: --spacing, else 1 mm
    RawOptions given;
    given.spacingMm = {{0.1, 0.2, 0.3}};
    EXPECT_EQ(open({(dir / "plain.tif").string()}, given)->info().spacingMm,
              (std::array<double, 3>{0.1, 0.2, 0.3}));
    EXPECT_EQ(open({(dir / "plain.tif").string()})->info().spacingMm,
              (std::array<double, 3>{1, 1, 1}));

    TiffWriteOptions channels = ome;
    channels.description.replace(channels.description.find("SizeC=\"1\""), 9, "SizeC=\"2\"");
    writeTiff(dir / "channels.tif", 8, 6, planes, channels);
    EXPECT_THAT(test::errorOf([&] { open({(dir / "channels.tif").string()}); }),
                HasSubstr("channels.tif: a OME-XML hyperstack of 2 channels"));
    ij.description = "ImageJ=1.54f\nimages=9\nslices=9\nunit=micron\n";
    writeTiff(dir / "big-imagej.tif", 8, 6, planes, ij);
    EXPECT_THAT(test::errorOf([&] { open({(dir / "big-imagej.tif").string()}); }),
                HasSubstr("ImageJ says 9 images but the file has 3 pages"));
}

TEST(TiffMetadata, UnitsAndDamagedDescriptions) {
    EXPECT_EQ(tiff::unitToMm("\xc2\xb5m"), 1e-3);
    EXPECT_EQ(tiff::unitToMm("\\u00B5m"), 1e-3);
    EXPECT_EQ(tiff::unitToMm("micron"), 1e-3);
    EXPECT_EQ(tiff::unitToMm("nm"), 1e-6);
    EXPECT_EQ(tiff::unitToMm("cm"), 10.0);
    EXPECT_EQ(tiff::unitToMm("pixel"), std::nullopt);
    auto error = [](const std::string& description) {
        return test::errorOf([&] { tiff::parseTiffDescription(description, 1, 1, "f.tif"); });
    };
    EXPECT_THAT(error("<OME><Pixels PhysicalSizeX=\"-1\" SizeX=\"2\"/></OME>"),
                HasSubstr("f.tif: OME-XML PhysicalSizeX '-1' is not a positive number"));
    EXPECT_THAT(error("<OME><Pixels PhysicalSizeX=\"1\" PhysicalSizeXUnit=\"parsec\"/></OME>"),
                HasSubstr("PhysicalSizeXUnit 'parsec' is not a length unit"));
    EXPECT_THAT(error("ImageJ=1.5\nunit=micron\nspacing=abc\n"),
                HasSubstr("ImageJ spacing 'abc' is not a positive number"));
    EXPECT_EQ(error("ImageJ=1.5\nunit=pixel\nspacing=1\n"), "");  // uncalibrated
    EXPECT_EQ(error("<OME><Pixels PhysicalSizeX=\"1\""), "");     // cut short: nothing stated
}

TEST(Tiff, DamagedAndMismatchedFilesGiveErrorsThatNameThem) {
    test::TempDir dir;
    fs::create_directory(dir / "odd");
    for (int i = 0; i < 3; ++i)
        writeTiff<uint16_t>(dir / "odd" / ("s" + std::to_string(i) + ".tif"), i == 2 ? 6 : 5, 4,
                            {std::vector<uint16_t>(i == 2 ? 24 : 20, 1)});
    EXPECT_THAT(test::errorOf([&] { open({(dir / "odd").string()}); }),
                HasSubstr("s2.tif: 6 x 4 uint16 where " + (dir / "odd" / "s0.tif").string() +
                          " is 5 x 4 uint16"));

    fs::create_directory(dir / "types");
    writeTiff<uint16_t>(dir / "types" / "a.tif", 5, 4, {std::vector<uint16_t>(20, 1)});
    writeTiff<float>(dir / "types" / "b.tif", 5, 4, {std::vector<float>(20, 1)});
    EXPECT_THAT(test::errorOf([&] { open({(dir / "types").string()}); }),
                HasSubstr("b.tif: 5 x 4 float32 where"));

    TiffWriteOptions rgb;
    rgb.samplesPerPixel = 3;
    writeTiff<uint8_t>(dir / "rgb.tif", 5, 4, {std::vector<uint8_t>(20, 7)}, rgb);
    EXPECT_THAT(test::errorOf([&] { open({(dir / "rgb.tif").string()}); }),
                HasSubstr("rgb.tif: a 3-sample colour image"));

    // Cut short: the last strips are gone, found when that page is decoded.
    writeTiff(dir / "whole.tif", 64, 64, ramp<uint16_t>(64, 64, 2));
    std::string bytes = test::fileBytes(dir / "whole.tif");
    test::writeBytes(dir / "cut.tif", bytes.substr(0, bytes.size() * 3 / 4));
    const std::string cut = test::errorOf([&] {
        auto src = open({(dir / "cut.tif").string()});
        test::readAllPlanes(*src);
    });
    EXPECT_THAT(cut, HasSubstr("cut.tif: damaged after page 1 (libtiff: "));

    const char header[] = "II*\0\xff\xff\xff\x7f no image file directory there";
    test::writeBytes(dir / "notiff.tif", std::string(header, sizeof header - 1));
    EXPECT_THAT(test::errorOf([&] { open({(dir / "notiff.tif").string()}); }),
                HasSubstr("notiff.tif: not a readable TIFF file"));

    // Found by FuzzTiff: a 1 x 1 image in tiles of 16777200 x 12048 pixels. The tile buffer
    // must not be allocated (3 GB).
    const unsigned char hugeTiles[] = {
        0x49, 0x49, 0x2a, 0x00, 0x08, 0x00, 0x00, 0x00, 0x10, 0x00, 0x00, 0x01, 0x03, 0x00, 0x01,
        0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00,
        0x02, 0x02, 0x19, 0x00, 0x02, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00, 0x20, 0x00, 0x00,
        0x00, 0x03, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00, 0x08, 0x00, 0x00, 0x00, 0x06, 0x01,
        0x03, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x12, 0x01, 0x03, 0x08, 0x01,
        0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x15, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00,
        0x01, 0x00, 0x00, 0x00, 0x1c, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00,
        0x00, 0x31, 0x01, 0x02, 0x00, 0x90, 0xb7, 0x00, 0x00, 0xe6, 0x00, 0x00, 0x00, 0x32, 0x01,
        0x02, 0x00, 0x14, 0x00, 0x00, 0x00, 0x76, 0x01, 0x00, 0x00, 0x3d, 0x01, 0x03, 0x00, 0x01,
        0x00, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x42, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00,
        0xff, 0xff, 0xff, 0x00, 0x43, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00, 0x10, 0x2f, 0x00,
        0x00, 0x44, 0x01, 0x04, 0x00, 0x00, 0x00, 0x04, 0x00, 0xd6, 0x00, 0x00, 0x00, 0x45, 0x01,
        0x03, 0x00, 0x04, 0x00, 0x00, 0x00, 0xce, 0x00, 0x00, 0x00, 0x53, 0x01, 0x03, 0x00, 0x01,
        0x00, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1c, 0x00, 0x2b, 0x00,
        0x24, 0x00, 0x24, 0x00, 0xf5, 0x01, 0x00, 0x00, 0x00, 0xe6, 0x00, 0x7a, 0x2f, 0x63, 0x6f,
        0x72, 0x70, 0x75, 0x73, 0x2f, 0x74, 0x69, 0x66, 0x66, 0x2f, 0x74, 0x69, 0x6c, 0x65, 0xa3,
        0xfa, 0x87, 0xbe, 0x7e, 0x00, 0xd8, 0xbc, 0x28, 0x01,
    };
    test::writeBytes(dir / "tiles.tif",
                     std::string(reinterpret_cast<const char*>(hugeTiles), sizeof hugeTiles));
    EXPECT_THAT(test::errorOf([&] {
                    auto src = open({(dir / "tiles.tif").string()});
                    test::readAllPlanes(*src);
                }),
                HasSubstr("tiles.tif: tiles of "));

    // Through the binary: a clear error, a non-zero exit, nothing written.
    test::expectConvertRefused(dir / "odd", dir / "odd.volcast", "s2.tif: 6 x 4 uint16");
}

TEST(Tiff, TheSameVolumeFromRawAndFromTiffGivesTheSameStore) {
    test::TempDir dir;
    const uint32_t w = 45, h = 38, d = 40;
    auto planes = ramp<uint16_t>(w, h, d);
    for (auto& p : planes)  // a background to make the store sparse
        for (size_t i = 0; i < p.size(); ++i)
            if (i % w < 9) p[i] = 0;
    fs::create_directory(dir / "stack");
    std::string raw;
    for (uint32_t z = 0; z < d; ++z) {
        writeTiff<uint16_t>(dir / "stack" / ("z" + std::to_string(z) + ".tif"), w, h, {planes[z]});
        raw.append(reinterpret_cast<const char*>(planes[z].data()), planes[z].size() * 2);
    }
    test::writeBytes(dir / "vol_45x38x40_uint16.raw", raw);
    const std::string common = " -q --background 0 --spacing 0.5,0.5,0.8";
    ASSERT_EQ(volcastCommand("convert " + q(dir / "stack") + common + " -o " + q(dir / "t.volcast"))
                  .exitCode,
              0);
    ASSERT_EQ(volcastCommand("convert " + q(dir / "vol_45x38x40_uint16.raw") + common + " -o " +
                             q(dir / "r.volcast"))
                  .exitCode,
              0);
    store::StoreReader t(dir / "t.volcast"), r(dir / "r.volcast");
    EXPECT_EQ(t.manifest().sourceFormat, "tiff");
    ASSERT_EQ(t.manifest().levels.size(), r.manifest().levels.size());
    EXPECT_EQ(t.manifest().files.size(), r.manifest().files.size());
    for (size_t l = 0; l < t.manifest().levels.size(); ++l) {
        SCOPED_TRACE(l);
        EXPECT_EQ(t.manifest().levels[l].activeVoxels, r.manifest().levels[l].activeVoxels);
        EXPECT_EQ(t.manifest().levels[l].chunkFiles, r.manifest().levels[l].chunkFiles);
        EXPECT_EQ(t.readLevel(int(l), store::Channel::Density),
                  r.readLevel(int(l), store::Channel::Density));
    }
}

TEST(Tiff, InfoDescribesATiffBeforeConversion) {
    test::TempDir dir;
    TiffWriteOptions o;
    o.description = "ImageJ=1.54f\nimages=3\nunit=mm\nspacing=1.25\n";
    o.xResolution = o.yResolution = 2;
    writeTiff(dir / "scan.tif", 8, 6, ramp<int16_t>(8, 6, 3), o);
    const CommandResult r = volcastCommand("info " + q(dir / "scan.tif"));
    EXPECT_EQ(r.exitCode, 0) << r.output;
    EXPECT_THAT(r.output, HasSubstr("(tiff, int16)"));
    EXPECT_THAT(r.output, HasSubstr("dims:         8 x 6 x 3 voxels"));
    EXPECT_THAT(r.output, HasSubstr("spacing:      0.5 x 0.5 x 1.25 mm"));
}

}  // namespace
}  // namespace volcast
