#pragma once
// Synthetic DICOM for the tests, written with GDCM: data sets, single-frame slices and axial
// series whose voxel values say where they are (stored(i, j, k)).

#include <gdcmDataSet.h>
#include <gdcmItem.h>
#include <gdcmSequenceOfItems.h>
#include <gdcmWriter.h>

#include <gtest/gtest.h>

#include <array>
#include <cstdint>
#include <filesystem>
#include <initializer_list>
#include <optional>
#include <sstream>
#include <string>
#include <vector>

namespace volcast::dicomfixture {

namespace fs = std::filesystem;

inline void putText(gdcm::DataSet& ds, uint16_t g, uint16_t e, gdcm::VR vr, std::string v) {
    if (v.size() % 2) v.push_back(vr == gdcm::VR::UI ? '\0' : ' ');
    gdcm::DataElement de(gdcm::Tag(g, e));
    de.SetVR(vr);
    de.SetByteValue(v.data(), uint32_t(v.size()));
    ds.Replace(de);
}

inline void putUS(gdcm::DataSet& ds, uint16_t g, uint16_t e, uint16_t v,
                  gdcm::VR vr = gdcm::VR::US) {
    gdcm::DataElement de(gdcm::Tag(g, e));
    de.SetVR(vr);
    de.SetByteValue(reinterpret_cast<const char*>(&v), 2);
    ds.Replace(de);
}

/// A binary element of @p values of T (FD, UL, US) in little-endian order.
template <typename T>
void putBinary(gdcm::DataSet& ds, uint16_t g, uint16_t e, gdcm::VR vr,
               const std::vector<T>& values) {
    gdcm::DataElement de(gdcm::Tag(g, e));
    de.SetVR(vr);
    de.SetByteValue(reinterpret_cast<const char*>(values.data()),
                    uint32_t(values.size() * sizeof(T)));
    ds.Replace(de);
}

inline void putSequence(gdcm::DataSet& ds, uint16_t g, uint16_t e,
                        const std::vector<gdcm::DataSet>& items) {
    gdcm::SmartPointer<gdcm::SequenceOfItems> sq = new gdcm::SequenceOfItems;
    sq->SetLengthToUndefined();
    for (const auto& d : items) {
        gdcm::Item item;
        item.SetVLToUndefined();
        item.GetNestedDataSet() = d;
        sq->AddItem(item);
    }
    gdcm::DataElement de(gdcm::Tag(g, e));
    de.SetVR(gdcm::VR::SQ);
    de.SetValue(*sq);
    de.SetVLToUndefined();
    ds.Replace(de);
}

inline std::string dsValues(std::initializer_list<double> v) {
    std::ostringstream os;
    os.precision(10);
    bool firstValue = true;
    for (double x : v) {
        os << (firstValue ? "" : "\\") << x;
        firstValue = false;
    }
    return os.str();
}

using Vec3 = std::array<double, 3>;
using Iop = std::array<double, 6>;

/// What every synthetic slice of a series shares.
struct Series {
    std::string uid = "1.2.826.0.1.3680043.9.7777.1";
    std::string seriesNumber = "3";
    std::string modality = "CT";
    int64_t rows = 6;
    int64_t columns = 5;      // not square: catches x/y swaps
    double rowSpacing = 0.5;  // PixelSpacing[0]: between rows (along j)
    double colSpacing = 0.8;  // PixelSpacing[1]: between columns (along i)
    int bitsStored = 16;
    bool isSigned = true;
    std::string photometric = "MONOCHROME2";
    std::optional<int> padding;
};

struct Slice {
    Vec3 ipp{0, 0, 0};
    Iop iop{1, 0, 0, 0, 1, 0};
    double slope = 1.0;
    double intercept = 0.0;
    int instance = 1;
};

/// The stored value of synthetic voxel (i, j) of slice k.
inline int stored(int64_t i, int64_t j, int64_t k) {
    return int(i + 10 * j + 100 * k);
}

inline gdcm::DataSet baseDataSet(const Series& s, int64_t frames, int instance) {
    gdcm::DataSet ds;
    const std::string sop =
        frames > 1 ? "1.2.840.10008.5.1.4.1.1.2.1" : "1.2.840.10008.5.1.4.1.1.2";
    putText(ds, 0x0008, 0x0016, gdcm::VR::UI, sop);
    putText(ds, 0x0008, 0x0018, gdcm::VR::UI, s.uid + ".9." + std::to_string(instance));
    putText(ds, 0x0008, 0x0060, gdcm::VR::CS, s.modality);
    putText(ds, 0x0008, 0x0070, gdcm::VR::LO, "VOLCAST TEST");
    putText(ds, 0x0008, 0x103E, gdcm::VR::LO, "synthetic");
    putText(ds, 0x0010, 0x0010, gdcm::VR::PN, "Secret^Patient");
    putText(ds, 0x0010, 0x0020, gdcm::VR::LO, "ID-12345");
    putText(ds, 0x0020, 0x000D, gdcm::VR::UI, s.uid + ".0");
    putText(ds, 0x0020, 0x000E, gdcm::VR::UI, s.uid);
    putText(ds, 0x0020, 0x0011, gdcm::VR::IS, s.seriesNumber);
    putText(ds, 0x0020, 0x0013, gdcm::VR::IS, std::to_string(instance));
    putUS(ds, 0x0028, 0x0002, 1);
    putText(ds, 0x0028, 0x0004, gdcm::VR::CS, s.photometric);
    if (frames > 1) putText(ds, 0x0028, 0x0008, gdcm::VR::IS, std::to_string(frames));
    putUS(ds, 0x0028, 0x0010, uint16_t(s.rows));
    putUS(ds, 0x0028, 0x0011, uint16_t(s.columns));
    putUS(ds, 0x0028, 0x0100, 16);
    putUS(ds, 0x0028, 0x0101, uint16_t(s.bitsStored));
    putUS(ds, 0x0028, 0x0102, uint16_t(s.bitsStored - 1));
    putUS(ds, 0x0028, 0x0103, s.isSigned ? 1 : 0);
    if (s.padding)
        putUS(ds, 0x0028, 0x0120, uint16_t(int16_t(*s.padding)),
              s.isSigned ? gdcm::VR::SS : gdcm::VR::US);
    putText(ds, 0x0028, 0x1050, gdcm::VR::DS, "40");
    putText(ds, 0x0028, 0x1051, gdcm::VR::DS, "400");
    return ds;
}

inline void putPixels(gdcm::DataSet& ds, const std::vector<uint16_t>& words) {
    gdcm::DataElement de(gdcm::Tag(0x7FE0, 0x0010));
    de.SetVR(gdcm::VR::OW);
    de.SetByteValue(reinterpret_cast<const char*>(words.data()), uint32_t(words.size() * 2));
    ds.Replace(de);
}

inline void writeDataSet(const fs::path& path, const gdcm::DataSet& ds) {
    gdcm::Writer w;
    w.SetFileName(path.string().c_str());
    w.GetFile().SetDataSet(ds);
    w.GetFile().GetHeader().SetDataSetTransferSyntax(gdcm::TransferSyntax::ExplicitVRLittleEndian);
    ASSERT_TRUE(w.Write()) << path;
}

/// The pixels of slice @p k: stored(i, j, k), or @p value everywhere when given.
inline std::vector<uint16_t> slicePixels(const Series& s, int64_t k,
                                         std::optional<int> value = {}) {
    std::vector<uint16_t> px(size_t(s.rows * s.columns));
    for (int64_t j = 0; j < s.rows; ++j)
        for (int64_t i = 0; i < s.columns; ++i)
            px[size_t(j * s.columns + i)] = uint16_t(value ? *value : stored(i, j, k));
    return px;
}

/// The data set of a single-frame slice with the given pixels.
inline gdcm::DataSet sliceDataSet(const Series& s, const Slice& sl,
                                  const std::vector<uint16_t>& pixels) {
    gdcm::DataSet ds = baseDataSet(s, 1, sl.instance);
    putText(ds, 0x0020, 0x0032, gdcm::VR::DS, dsValues({sl.ipp[0], sl.ipp[1], sl.ipp[2]}));
    putText(ds, 0x0020, 0x0037, gdcm::VR::DS,
            dsValues({sl.iop[0], sl.iop[1], sl.iop[2], sl.iop[3], sl.iop[4], sl.iop[5]}));
    putText(ds, 0x0028, 0x0030, gdcm::VR::DS, dsValues({s.rowSpacing, s.colSpacing}));
    putText(ds, 0x0018, 0x0050, gdcm::VR::DS, "1.0");
    putText(ds, 0x0018, 0x0088, gdcm::VR::DS, "0.625");  // wrong on purpose: positions rule
    putText(ds, 0x0028, 0x1052, gdcm::VR::DS, dsValues({sl.intercept}));
    putText(ds, 0x0028, 0x1053, gdcm::VR::DS, dsValues({sl.slope}));
    putPixels(ds, pixels);
    return ds;
}

/// One single-frame file per slice with the given pixels.
inline void writeSlice(const fs::path& path, const Series& s, const Slice& sl,
                       const std::vector<uint16_t>& pixels) {
    writeDataSet(path, sliceDataSet(s, sl, pixels));
}

/// One single-frame file per slice; pixel values stored(i, j, pixelIndex).
inline void writeSlice(const fs::path& path, const Series& s, const Slice& sl, int64_t pixelIndex) {
    writeSlice(path, s, sl, slicePixels(s, pixelIndex));
}

/// Axial slices at z = z0 + k * dz, written in reverse order with reversed instance numbers.
inline std::vector<fs::path> writeAxialSeries(const fs::path& dir, const Series& s,
                                              const std::vector<double>& z) {
    std::vector<fs::path> files;
    for (size_t k = 0; k < z.size(); ++k) {
        Slice sl;
        sl.ipp = {-10.0, 20.0, z[k]};
        sl.instance = int(z.size() - k);
        sl.intercept = s.modality == "CT" ? -1024 : 0;
        const fs::path p = dir / ("IM" + std::to_string(sl.instance) + ".dcm");
        writeSlice(p, s, sl, int64_t(k));
        files.push_back(p);
    }
    return files;
}

}  // namespace volcast::dicomfixture
