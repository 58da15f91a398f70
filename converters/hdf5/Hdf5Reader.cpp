#include "converters/hdf5/Hdf5Reader.h"

#include "core/Error.h"
#include "core/Log.h"
#include "core/System.h"

#include <hdf5.h>
#include <zlib.h>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <mutex>
#include <vector>

namespace fs = std::filesystem;

namespace volcast {
namespace {

/// An HDF5 identifier, closed with its own close function.
class Hid {
public:
    Hid() = default;
    Hid(hid_t id, herr_t (*close)(hid_t)) : mId(id), mClose(close) {}
    ~Hid() { reset(); }
    Hid(Hid&& o) noexcept : mId(o.mId), mClose(o.mClose) { o.mId = -1; }
    Hid& operator=(Hid&& o) noexcept {
        if (this != &o) {
            reset();
            std::swap(mId, o.mId);
            mClose = o.mClose;
        }
        return *this;
    }
    hid_t get() const { return mId; }
    bool valid() const { return mId >= 0; }

private:
    void reset() {
        if (mId >= 0 && mClose) mClose(mId);
        mId = -1;
    }
    hid_t mId = -1;
    herr_t (*mClose)(hid_t) = nullptr;
};

/// HDF5 prints its error stack by default; volcast keeps it for the error that names the file.
void quietErrors() {
    static std::once_flag once;
    std::call_once(once, [] { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); });
}

/// " (HDF5: <the innermost message of the error stack>)", or "" when it is empty; clears it.
std::string why() {
    std::string message;
    H5Ewalk2(
        H5E_DEFAULT, H5E_WALK_DOWNWARD,
        [](unsigned, const H5E_error2_t* e, void* out) -> herr_t {
            if (e->desc && *e->desc) *static_cast<std::string*>(out) = e->desc;
            return 0;
        },
        &message);
    H5Eclear2(H5E_DEFAULT);
    return message.empty() ? "" : " (HDF5: " + message + ")";
}

/// FILE and DATASET of "FILE:/DATASET" (the longest prefix that is a file); DATASET is empty
/// when @p input names a file alone.
std::pair<std::string, std::string> splitInput(const std::string& input) {
    std::error_code ec;
    if (fs::is_regular_file(input, ec)) return {input, ""};
    for (size_t at = input.rfind(':'); at != std::string::npos && at > 0;
         at = input.rfind(':', at - 1))
        if (fs::is_regular_file(input.substr(0, at), ec))
            return {input.substr(0, at), input.substr(at + 1)};
    return {input, ""};
}

/// The dtype volcast reads a dataset type as, and the memory type HDF5 converts it to.
struct ReadType {
    DType dtype;
    hid_t memory;
};

ReadType readType(hid_t type, const std::string& where) {
    const H5T_class_t c = H5Tget_class(type);
    const size_t size = H5Tget_size(type);
    const bool isSigned = c == H5T_INTEGER && H5Tget_sign(type) == H5T_SGN_2;
    if (c == H5T_INTEGER && size == 1)
        return isSigned ? ReadType{DType::Int8, H5T_NATIVE_SCHAR}
                        : ReadType{DType::UInt8, H5T_NATIVE_UCHAR};
    if (c == H5T_INTEGER && size == 2)
        return isSigned ? ReadType{DType::Int16, H5T_NATIVE_SHORT}
                        : ReadType{DType::UInt16, H5T_NATIVE_USHORT};
    if (c == H5T_INTEGER && size == 4)
        return isSigned ? ReadType{DType::Int32, H5T_NATIVE_INT}
                        : ReadType{DType::UInt32, H5T_NATIVE_UINT};
    // 64-bit integers: as float64 (exact up to 2^53), which is what volcast's float store keeps.
    if (c == H5T_INTEGER && size == 8) return {DType::Float64, H5T_NATIVE_DOUBLE};
    if (c == H5T_FLOAT && size <= 4) return {DType::Float32, H5T_NATIVE_FLOAT};
    if (c == H5T_FLOAT && size == 8) return {DType::Float64, H5T_NATIVE_DOUBLE};
    fail(ErrorCategory::Input, where, ": a ", size, "-byte ",
         c == H5T_INTEGER ? "integer"
         : c == H5T_FLOAT ? "float"
                          : "non-numeric",
         " type; volcast reads 8- to 64-bit integers and floats");
}

struct DatasetShape {
    int rank = 0;
    hsize_t dims[H5S_MAX_RANK] = {};
};

DatasetShape shapeOf(hid_t dataset) {
    DatasetShape s;
    Hid space(H5Dget_space(dataset), H5Sclose);
    s.rank = space.valid() ? H5Sget_simple_extent_ndims(space.get()) : -1;
    if (s.rank > 0) H5Sget_simple_extent_dims(space.get(), s.dims, nullptr);
    return s;
}

std::string describe(const std::string& name, hid_t dataset) {
    const DatasetShape s = shapeOf(dataset);
    std::string dims;
    for (int i = 0; i < s.rank; ++i) dims += str(i ? " x " : "", s.dims[i]);
    return name + " (" + dims + ")";
}

/// The file's datasets: "/path (dims)", and the names of the 3D ones.
struct Datasets {
    std::vector<std::string> described;
    std::vector<std::string> volumes;
};

Datasets datasetsOf(hid_t file) {
    Datasets out;
    H5Lvisit(
        file, H5_INDEX_NAME, H5_ITER_INC,
        [](hid_t group, const char* name, const H5L_info_t*, void* data) -> herr_t {
            Hid object(H5Oopen(group, name, H5P_DEFAULT), H5Oclose);
            if (!object.valid() || H5Iget_type(object.get()) != H5I_DATASET) return 0;
            auto& d = *static_cast<Datasets*>(data);
            const std::string path = std::string("/") + name;
            d.described.push_back(describe(path, object.get()));
            if (shapeOf(object.get()).rank == 3) d.volumes.push_back(path);
            return d.described.size() < 1000 ? 0 : 1;  // enough to list
        },
        &out);
    H5Eclear2(H5E_DEFAULT);
    return out;
}

std::string listed(const std::vector<std::string>& items) {
    std::string out;
    for (const auto& i : items) out += (out.empty() ? "" : ", ") + i;
    return out.empty() ? "none" : out;
}

/// The dataset to read: @p asked, else /exchange/data, else the only 3D dataset.
std::string chooseDataset(hid_t file, const std::string& asked, const std::string& path) {
    if (!asked.empty()) return asked;
    if (H5Lexists(file, "/exchange", H5P_DEFAULT) > 0 &&
        H5Lexists(file, "/exchange/data", H5P_DEFAULT) > 0)
        return "/exchange/data";
    const Datasets d = datasetsOf(file);
    if (d.volumes.size() == 1) return d.volumes[0];
    fail(ErrorCategory::Input, path, ": ",
         d.volumes.empty() ? "no 3D dataset" : "several 3D datasets", "; name one as ", path,
         ":/path/to/dataset (datasets: ", listed(d.described), ")");
}

/// The most chunks a dataset may have (2^24: a 4096^3 volume in 16^3 chunks).
constexpr double MAX_CHUNKS = double(1 << 24);

/// How a dataset is stored, as far as volcast checks it: HDF5 1.10 copies a chunk or compact
/// block of the size the dataset's shape says out of a buffer of the size the file says, so a
/// damaged size reads past HDF5's buffer (found by FuzzHdf5) unless it is checked first.
struct Storage {
    DatasetShape shape, chunk;  ///< chunk.rank 0: not chunked
    size_t valueBytes = 0;      ///< of the file's type
    int filters = 0;
    std::vector<H5Z_filter_t> filterIds;  ///< in the order they were applied when writing
};

/// The dataset's storage, checked: every filter available in this library, and a compact or
/// contiguous block stored in at least the bytes it holds (0: never written, fill values).
Storage storageOf(hid_t dataset, const DatasetShape& shape, hid_t type, const std::string& where) {
    Storage st;
    st.shape = shape;
    st.valueBytes = H5Tget_size(type);
    Hid dcpl(H5Dget_create_plist(dataset), H5Pclose);
    if (!dcpl.valid()) fail(ErrorCategory::Input, where, ": unreadable dataset properties", why());
    st.filters = std::max(0, H5Pget_nfilters(dcpl.get()));
    for (int i = 0; i < st.filters; ++i) {
        unsigned flags = 0, config = 0;
        size_t values = 0;
        char name[128] = {};
        const H5Z_filter_t id = H5Pget_filter2(dcpl.get(), unsigned(i), &flags, &values, nullptr,
                                               sizeof name, name, &config);
        if (id < 0 || H5Zfilter_avail(id) <= 0)
            fail(ErrorCategory::Input, where, ": compressed with filter ", id, " (", name,
                 "), which this HDF5 library cannot decode (HDF5_PLUGIN_PATH may name a plugin "
                 "for it)");
        st.filterIds.push_back(id);
    }
    const H5D_layout_t layout = H5Pget_layout(dcpl.get());
    if (layout == H5D_CHUNKED) {
        st.chunk.rank = H5Pget_chunk(dcpl.get(), H5S_MAX_RANK, st.chunk.dims);
        if (st.chunk.rank != 3 || !st.chunk.dims[0] || !st.chunk.dims[1] || !st.chunk.dims[2])
            fail(ErrorCategory::Input, where, ": chunks of rank ", st.chunk.rank);
        // HDF5 allocates a whole chunk to read one, whatever the dataset's extent: a damaged
        // chunk size must not cost more than the part of it inside the dataset (twice, plus
        // room for small datasets in large chunks).
        double whole = double(st.valueBytes), inside = double(st.valueBytes);
        for (int a = 0; a < 3; ++a) {
            whole *= double(st.chunk.dims[a]);
            inside *= double(std::min(st.chunk.dims[a], shape.dims[a]));
        }
        // Every chunk is checked before it is read (checkChunkLayer): a damaged chunk shape
        // must not make that billions of checks.
        double chunks = 1;
        for (int a = 0; a < 3; ++a)
            chunks *= std::ceil(double(shape.dims[a]) / double(st.chunk.dims[a]));
        if (whole > 2 * inside + double(64 << 20) || chunks > double(MAX_CHUNKS))
            fail(ErrorCategory::Input, where, ": chunks of ", st.chunk.dims[0], " x ",
                 st.chunk.dims[1], " x ", st.chunk.dims[2], " for a dataset of ", shape.dims[0],
                 " x ", shape.dims[1], " x ", shape.dims[2]);
        return st;
    }
    const double need = double(shape.dims[0]) * double(shape.dims[1]) * double(shape.dims[2]) *
                        double(st.valueBytes);
    const hsize_t stored = H5Dget_storage_size(dataset);
    if (stored != 0 && double(stored) < need)
        fail(ErrorCategory::Input, where, ": stored in ", stored, " bytes but holds ", need);
    return st;
}

/// How many bytes zlib data @p in inflates to, counting at most @p limit.
uint64_t inflatedSize(const std::vector<uint8_t>& in, uint64_t limit) {
    z_stream z{};
    if (inflateInit(&z) != Z_OK) return 0;
    std::vector<uint8_t> out(size_t(std::min<uint64_t>(limit, 1 << 20)));
    uint64_t total = 0;
    z.next_in = const_cast<Bytef*>(in.data());
    z.avail_in = uInt(in.size());
    int rc = Z_OK;
    while (rc == Z_OK && total < limit) {
        z.next_out = out.data();
        z.avail_out = uInt(std::min<uint64_t>(out.size(), limit - total));
        rc = inflate(&z, Z_NO_FLUSH);
        total += z.next_out - out.data();
        if (rc == Z_BUF_ERROR && z.avail_in == 0) break;  // the data ends early
    }
    inflateEnd(&z);
    return total;
}

/// The size the stored bytes @p raw of a chunk decode to through the filters @p mask did not
/// skip, for pipelines of deflate, shuffle and Fletcher-32; nullopt with any other filter
/// (whose output size only HDF5 knows).
std::optional<uint64_t> decodedSize(const std::vector<uint8_t>& raw, const Storage& st,
                                    unsigned mask, uint64_t chunkBytes) {
    uint64_t size = raw.size();
    bool inflated = false;
    for (int i = int(st.filterIds.size()) - 1; i >= 0; --i) {
        if (mask & (1u << i)) continue;
        const H5Z_filter_t id = st.filterIds[size_t(i)];
        if (id == H5Z_FILTER_SHUFFLE) continue;
        if (id == H5Z_FILTER_FLETCHER32 && !inflated) {
            size = size < 4 ? 0 : size - 4;
            continue;
        }
        if (id != H5Z_FILTER_DEFLATE || inflated) return std::nullopt;
        std::vector<uint8_t> stream(raw.begin(), raw.begin() + std::ptrdiff_t(size));
        size = inflatedSize(stream, chunkBytes + 1);
        inflated = true;
    }
    return size;
}

/// Every chunk of z-layer @p layer must hold exactly the chunk's bytes once decoded: stored
/// unfiltered (no filters, or all skipped), in exactly that many bytes; deflated, inflating
/// to exactly that many (HDF5 1.10 copies the chunk's size out of whatever the filters made).
void checkChunkLayer(hid_t dataset, const Storage& st, hsize_t layer, const std::string& where) {
    const hsize_t* c = st.chunk.dims;
    const hsize_t chunkBytes = c[0] * c[1] * c[2] * st.valueBytes;
    const unsigned allSkipped = st.filters >= 32 ? ~0u : (1u << st.filters) - 1;
    std::vector<uint8_t> raw;
    for (hsize_t y = 0; y < st.shape.dims[1]; y += c[1])
        for (hsize_t x = 0; x < st.shape.dims[2]; x += c[2]) {
            const hsize_t offset[3] = {layer * c[0], y, x};
            unsigned mask = 0;
            haddr_t address = HADDR_UNDEF;
            hsize_t size = 0;
            if (H5Dget_chunk_info_by_coord(dataset, offset, &mask, &address, &size) < 0)
                fail(ErrorCategory::Input, where, ": the chunk index is damaged", why());
            if (address == HADDR_UNDEF) continue;  // never written: fill values
            const std::string chunk = str("the chunk at (", offset[0], ", ", y, ", ", x, ")");
            if (st.filters == 0 || (mask & allSkipped) == allSkipped) {
                if (size != chunkBytes)  // HDF5 would allocate and read what the index says
                    fail(ErrorCategory::Input, where, ": ", chunk, " is stored in ", size,
                         " bytes but holds ", chunkBytes);
                continue;
            }
            // Compressed data is at most slightly larger than what it holds.
            if (size > 2 * chunkBytes + 4096)
                fail(ErrorCategory::Input, where, ": ", chunk, " is stored in ", size,
                     " bytes for ", chunkBytes);
            // H5Dread_chunk sizes its copy by its own lookup: it must agree with the index's.
            hsize_t readSize = 0;
            if (H5Dget_chunk_storage_size(dataset, offset, &readSize) < 0 || readSize != size)
                fail(ErrorCategory::Input, where, ": the chunk index is damaged at ", chunk, why());
            raw.resize(size_t(size));
            uint32_t readMask = 0;
            if (H5Dread_chunk(dataset, H5P_DEFAULT, offset, &readMask, raw.data()) < 0)
                fail(ErrorCategory::Input, where, ": ", chunk, " cannot be read", why());
            const auto decoded = decodedSize(raw, st, readMask, chunkBytes);
            if (decoded && *decoded > chunkBytes)
                fail(ErrorCategory::Input, where, ": ", chunk, " decodes to more than the ",
                     chunkBytes, " bytes it holds");
            if (decoded && *decoded < chunkBytes)
                fail(ErrorCategory::Input, where, ": ", chunk, " decodes to ", *decoded,
                     " bytes but holds ", chunkBytes);
        }
}

/// Dataset access with a chunk cache that holds one z-layer of chunks, so that reading plane
/// by plane decodes each chunk once (bounded: an eighth of the memory, at least 64 MiB).
Hid accessProperties(const Storage& st, size_t valueBytes) {
    const DatasetShape &shape = st.shape, &chunk = st.chunk;
    Hid dapl(H5Pcreate(H5P_DATASET_ACCESS), H5Pclose);
    if (chunk.rank == 3) {
        const double layer = std::ceil(double(shape.dims[1]) / double(chunk.dims[1])) *
                             std::ceil(double(shape.dims[2]) / double(chunk.dims[2]));
        const double bytes =
            layer * double(chunk.dims[0] * chunk.dims[1] * chunk.dims[2]) * double(valueBytes);
        const double cap = std::max(64.0 * (1 << 20), double(physicalMemoryBytes()) / 8);
        const size_t slots = size_t(std::clamp(layer * 10 + 1, 521.0, 1e7));
        H5Pset_chunk_cache(dapl.get(), slots, size_t(std::min(bytes, cap)), 1.0);
    }
    return dapl;
}

/// The spacing the dataset states in its element_size_um attribute (z, y, x), in mm.
std::optional<std::array<double, 3>> statedSpacing(hid_t dataset, const std::string& where) {
    if (H5Aexists(dataset, "element_size_um") <= 0) return std::nullopt;
    Hid attribute(H5Aopen(dataset, "element_size_um", H5P_DEFAULT), H5Aclose);
    Hid space(H5Aget_space(attribute.get()), H5Sclose);
    double zyx[3] = {0, 0, 0};
    if (!attribute.valid() || H5Sget_simple_extent_npoints(space.get()) != 3 ||
        H5Aread(attribute.get(), H5T_NATIVE_DOUBLE, zyx) < 0)
        fail(ErrorCategory::Input, where, ": element_size_um is not three numbers", why());
    for (double v : zyx)
        if (!(v > 0) || !std::isfinite(v))
            fail(ErrorCategory::Input, where, ": element_size_um holds ", v,
                 ", not a positive size");
    return std::array<double, 3>{zyx[2] * 1e-3, zyx[1] * 1e-3, zyx[0] * 1e-3};
}

class Hdf5Source final : public VolumeSource {
public:
    Hdf5Source(VolumeInfo info, Hid file, Hid dataset, ReadType type, Storage storage,
               std::string where)
        : mInfo(std::move(info)),
          mFile(std::move(file)),
          mDataset(std::move(dataset)),
          mType(type),
          mStorage(storage),
          mWhere(std::move(where)),
          mSpace(H5Dget_space(mDataset.get()), H5Sclose) {}

    const VolumeInfo& info() const override { return mInfo; }
    int64_t nextPlane() const override { return mNext; }
    void rewind() override { mNext = 0; }
    void selectPlanes(int64_t first, int64_t end) override {
        checkSelection(first, end);
        mNext = first;  // planes are hyperslabs: any one reads on its own
    }

    void readPlanes(int64_t count, float* out) override {
        if (count < 0 || count > mInfo.dims[2] - mNext)
            fail(ErrorCategory::Internal, mWhere, ": asked for ", count, " planes from plane ",
                 mNext, " of ", mInfo.dims[2]);
        const hsize_t ny = hsize_t(mInfo.dims[1]), nx = hsize_t(mInfo.dims[0]);
        const size_t voxels = size_t(nx * ny);
        // On the first read, not at open: the caller checks a plane's size against its budget.
        mBytes.resize(voxels * size_t(dtypeSize(mType.dtype)));
        const hsize_t planeCount[3] = {1, ny, nx};
        Hid memory(H5Screate_simple(3, planeCount, nullptr), H5Sclose);
        for (int64_t p = 0; p < count; ++p, ++mNext) {
            const hsize_t start[3] = {hsize_t(mNext), 0, 0};
            if (mStorage.chunk.rank == 3 && hsize_t(mNext) % mStorage.chunk.dims[0] == 0)
                checkChunkLayer(mDataset.get(), mStorage, hsize_t(mNext) / mStorage.chunk.dims[0],
                                mWhere);
            if (H5Sselect_hyperslab(mSpace.get(), H5S_SELECT_SET, start, nullptr, planeCount,
                                    nullptr) < 0 ||
                H5Dread(mDataset.get(), mType.memory, memory.get(), mSpace.get(), H5P_DEFAULT,
                        mBytes.data()) < 0)
                fail(ErrorCategory::Input, mWhere, ": plane ", mNext, " cannot be read", why());
            convertToFloat(mType.dtype, mBytes.data(), out + size_t(p) * voxels, voxels, false);
        }
    }

private:
    VolumeInfo mInfo;
    Hid mFile, mDataset;
    ReadType mType;
    Storage mStorage;
    std::string mWhere;
    Hid mSpace;
    int64_t mNext = 0;
    std::vector<uint8_t> mBytes;
};

/// A dataset opened and checked, with what volcast needs of it.
struct Opened {
    Hid file, dataset;
    std::string name, where;
    DatasetShape shape;
    ReadType read{DType::UInt8, H5T_NATIVE_UCHAR};
    Storage storage;
    std::optional<std::array<double, 3>> stated;
};

Opened openDataset(const std::string& path, const std::string& asked) {
    Opened o;
    o.file = Hid(H5Fopen(path.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
    if (!o.file.valid()) fail(ErrorCategory::Input, path, ": not a readable HDF5 file", why());
    o.name = chooseDataset(o.file.get(), asked, path);
    o.where = path + ":" + o.name;
    Hid probe(H5Dopen2(o.file.get(), o.name.c_str(), H5P_DEFAULT), H5Dclose);
    if (!probe.valid())
        fail(ErrorCategory::Input, o.where,
             ": no such dataset (datasets: ", listed(datasetsOf(o.file.get()).described), ")");
    o.shape = shapeOf(probe.get());
    if (o.shape.rank != 3)
        fail(ErrorCategory::Input, o.where, ": a dataset of rank ", o.shape.rank,
             "; volcast reads 3D datasets (z, y, x)");
    Hid type(H5Dget_type(probe.get()), H5Tclose);
    o.read = readType(type.get(), o.where);
    o.storage = storageOf(probe.get(), o.shape, type.get(), o.where);
    o.stated = statedSpacing(probe.get(), o.where);
    probe = Hid();
    o.dataset = Hid(H5Dopen2(o.file.get(), o.name.c_str(),
                             accessProperties(o.storage, size_t(dtypeSize(o.read.dtype))).get()),
                    H5Dclose);
    if (!o.dataset.valid()) fail(ErrorCategory::Input, o.where, ": cannot be opened", why());
    return o;
}

/// HDF5 1.10 allocates what damaged sizes in a file's metadata say and dereferences the null
/// of a failed allocation (found by FuzzHdf5: SIGSEGV in its metadata cache), and it takes no
/// allocator. So a child process first opens the file, walks to the dataset and reads its
/// whole chunk index: a crash there refuses the file; errors are left to the real open, which
/// reports them itself.
void probeInChild(const std::string& path, const std::string& asked) {
    std::fflush(nullptr);
    const pid_t pid = fork();
    if (pid < 0) return;  // no child: the open goes on unprobed
    if (pid == 0) {
        try {
            const Opened o = openDataset(path, asked);
            if (o.storage.chunk.rank == 3) {  // counting the chunks walks the whole index
                Hid space(H5Dget_space(o.dataset.get()), H5Sclose);
                hsize_t count = 0;
                H5Dget_num_chunks(o.dataset.get(), space.get(), &count);
            }
        } catch (...) {
        }
        _exit(0);
    }
    int status = 0;
    while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
    }
    // The child exits 0 unless HDF5 crashed it (a signal, or a sanitizer's exit code).
    if (WIFSIGNALED(status))
        fail(ErrorCategory::Input, path, ": damaged: the HDF5 library crashed reading it (signal ",
             WTERMSIG(status), ")");
    if (WIFEXITED(status) && WEXITSTATUS(status) != 0)
        fail(ErrorCategory::Input, path, ": damaged: the HDF5 library failed reading it (exit ",
             WEXITSTATUS(status), ")");
}

}  // namespace

bool isHdf5Input(const std::string& input) {
    const auto [file, dataset] = splitInput(input);
    std::error_code ec;
    if (!fs::is_regular_file(file, ec)) return false;
    quietErrors();
    const htri_t is = H5Fis_hdf5(file.c_str());
    H5Eclear2(H5E_DEFAULT);
    return is > 0;
}

std::unique_ptr<VolumeSource> openHdf5(const std::string& input, const RawOptions& options) {
    quietErrors();
    const auto [path, asked] = splitInput(input);
    probeInChild(path, asked);
    Opened o = openDataset(path, asked);
    VolumeInfo info;
    info.dims = {int64_t(o.shape.dims[2]), int64_t(o.shape.dims[1]), int64_t(o.shape.dims[0])};
    checkedVoxelCount(info.dims, o.where);
    info.dtype = o.read.dtype;
    if (o.stated) {
        info.spacingMm = *o.stated;
        if (options.spacingMm)
            logWarning(str(o.where, ": element_size_um states the spacing; --spacing is ignored"));
    } else if (options.spacingMm) {
        info.spacingMm = *options.spacingMm;
    } else {
        logWarning(str(o.where, ": no spacing stated: 1 mm assumed (pass --spacing X,Y,Z)"));
    }
    info.source = input;
    info.name = fs::path(path).filename().string() + ":" + o.name;
    info.format = "hdf5";
    info.metadata["hdf5Dataset"] = o.name;
    applyModality(info, options.modality);
    return std::make_unique<Hdf5Source>(std::move(info), std::move(o.file), std::move(o.dataset),
                                        o.read, o.storage, o.where);
}

}  // namespace volcast
