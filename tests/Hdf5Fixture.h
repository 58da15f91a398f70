#pragma once
// HDF5 files for the tests and the HDF5 fuzz target's seeds, written with the HDF5 library.

#include <hdf5.h>

#include <filesystem>
#include <functional>
#include <numeric>
#include <stdexcept>
#include <string>
#include <vector>

namespace volcast::test {

struct DatasetSpec {
    std::string name;            ///< "/exchange/data"
    hid_t type;                  ///< file and memory type, e.g. H5T_NATIVE_UINT16
    std::vector<hsize_t> dims;   ///< slowest first: z, y, x
    std::vector<hsize_t> chunk;  ///< empty: contiguous
    int gzip = 0;
    std::vector<double> elementSizeUm;  ///< z, y, x; empty: none
    hid_t memory = -1;                  ///< the values' type in memory, when not @c type
};

/// Writes datasets of value(index) = T(index % 5000 * 1.5 - 300) into one new HDF5 file,
/// creating intermediate groups; throws std::runtime_error when HDF5 refuses.
template <typename T>
void writeHdf5(const std::filesystem::path& path, const std::vector<DatasetSpec>& specs) {
    auto check = [](bool ok, const std::string& what) {
        if (!ok) throw std::runtime_error("HDF5 fixture: cannot " + what);
    };
    const hid_t file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT);
    check(file >= 0, "create " + path.string());
    const hid_t lcpl = H5Pcreate(H5P_LINK_CREATE);
    H5Pset_create_intermediate_group(lcpl, 1);
    for (const DatasetSpec& s : specs) {
        const hid_t space = H5Screate_simple(int(s.dims.size()), s.dims.data(), nullptr);
        const hid_t dcpl = H5Pcreate(H5P_DATASET_CREATE);
        if (!s.chunk.empty()) H5Pset_chunk(dcpl, int(s.chunk.size()), s.chunk.data());
        if (s.gzip) H5Pset_deflate(dcpl, unsigned(s.gzip));
        const hid_t ds = H5Dcreate2(file, s.name.c_str(), s.type, space, lcpl, dcpl, H5P_DEFAULT);
        check(ds >= 0, "create " + s.name);
        const hsize_t n =
            std::accumulate(s.dims.begin(), s.dims.end(), hsize_t(1), std::multiplies<hsize_t>());
        std::vector<T> values(n);
        for (hsize_t i = 0; i < n; ++i) values[i] = T(double(i % 5000) * 1.5 - 300);
        const hid_t memory = s.memory >= 0 ? s.memory : s.type;
        check(H5Dwrite(ds, memory, H5S_ALL, H5S_ALL, H5P_DEFAULT, values.data()) >= 0,
              "write " + s.name);
        if (!s.elementSizeUm.empty()) {
            const hsize_t three = s.elementSizeUm.size();
            const hid_t aspace = H5Screate_simple(1, &three, nullptr);
            const hid_t a = H5Acreate2(ds, "element_size_um", H5T_NATIVE_DOUBLE, aspace,
                                       H5P_DEFAULT, H5P_DEFAULT);
            H5Awrite(a, H5T_NATIVE_DOUBLE, s.elementSizeUm.data());
            H5Aclose(a);
            H5Sclose(aspace);
        }
        H5Dclose(ds);
        H5Pclose(dcpl);
        H5Sclose(space);
    }
    H5Pclose(lcpl);
    H5Fclose(file);
}

}  // namespace volcast::test
