// The Python module volcast._volcast: a thin front end over libvolcast, as the volcast binary
// is. Keyword options are the commands' options, parsed by the same parsers (Commands.h), so
// the same options give the same store and the same image as the command line.
// python/volcast/__init__.py builds the Pythonic layer on top.
#include "Cli.h"
#include "Commands.h"

#include "converters/Convert.h"
#include "core/Error.h"
#include "core/Log.h"
#include "core/System.h"
#include "core/Version.h"
#include "render/Camera.h"
#include "render/Image.h"
#include "store/StoreReader.h"

#include <pybind11/functional.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <map>
#include <memory>
#include <optional>
#include <sstream>

namespace py = pybind11;
using namespace volcast;

namespace {

using Options = std::map<std::string, std::string>;

const cli::CommandSpec& command(const std::string& name) {
    for (const auto& c : cli::commands())
        if (c.name == name) return c;
    fail(ErrorCategory::Internal, "no command '", name, "'");
}

/// @p options as the command line gives them (a flag: an empty value), parsed by the
/// command's own parser.
cli::Args parseOptions(const std::string& name, const std::vector<std::string>& positional,
                       const Options& options) {
    const cli::CommandSpec& spec = command(name);
    std::vector<std::string> argv = positional;
    for (const auto& [key, value] : options) {
        argv.push_back("--" + key);
        const auto o = std::find_if(spec.options.begin(), spec.options.end(),
                                    [&](const cli::OptionSpec& s) { return s.name == key; });
        if (o != spec.options.end() && !o->valueName.empty()) argv.push_back(value);
    }
    return cli::parse(spec, argv);
}

/// Option name -> whether it takes a value, for the Python layer's keyword checks.
std::map<std::string, bool> optionNames(const std::string& name) {
    std::map<std::string, bool> out;
    for (const auto& o : command(name).options) out[o.name] = !o.valueName.empty();
    return out;
}

/// A C-contiguous 3D numpy array indexed [z, y, x] as a volume (x fastest, as a raw file).
class ArraySource : public VolumeSource {
public:
    ArraySource(py::array array, VolumeInfo info)
        : mArray(std::move(array)), mInfo(std::move(info)) {}
    const VolumeInfo& info() const override { return mInfo; }
    void readPlanes(int64_t count, float* out) override {
        if (count < 0 || mNext + count > mInfo.dims[2])
            fail(ErrorCategory::Internal, mInfo.source, ": planes ", mNext, "+", count, " beyond ",
                 mInfo.dims[2]);
        const size_t plane = size_t(mInfo.dims[0] * mInfo.dims[1]);
        const auto* base = static_cast<const uint8_t*>(mArray.data());
        const size_t bytes = plane * size_t(dtypeSize(mInfo.dtype));
        convertToFloat(mInfo.dtype, base + size_t(mNext) * bytes, out, plane * size_t(count),
                       false);
        mNext += count;
    }
    int64_t nextPlane() const override { return mNext; }
    void rewind() override { mNext = 0; }

private:
    py::array mArray;  // kept alive; read without the GIL (no reference counting there)
    VolumeInfo mInfo;
    int64_t mNext = 0;
};

DType arrayDType(const py::array& a) {
    const char kind = a.dtype().kind();
    const auto size = a.itemsize();
    if (kind == 'u' && size == 1) return DType::UInt8;
    if (kind == 'i' && size == 1) return DType::Int8;
    if (kind == 'u' && size == 2) return DType::UInt16;
    if (kind == 'i' && size == 2) return DType::Int16;
    if (kind == 'u' && size == 4) return DType::UInt32;
    if (kind == 'i' && size == 4) return DType::Int32;
    if (kind == 'f' && size == 4) return DType::Float32;
    if (kind == 'f' && size == 8) return DType::Float64;
    fail(ErrorCategory::Usage, "array of dtype ", std::string(py::str(a.dtype())),
         ": expected a numeric dtype");
}

void checkTriple(const std::array<double, 3>& v, const char* what, bool positive) {
    for (double x : v)
        if (!std::isfinite(x) || (positive && !(x > 0)))
            fail(ErrorCategory::Usage, what, " (", v[0], ", ", v[1], ", ", v[2],
                 "): ", positive ? "expected finite positive values" : "expected finite values");
}

VolumeInfo arrayInfo(const py::array& a, const std::array<double, 3>& spacing,
                     const std::array<double, 3>& origin, const std::array<double, 9>& direction) {
    if (a.ndim() != 3)
        fail(ErrorCategory::Usage, "array of ", a.ndim(),
             " dimensions: expected 3, indexed [z, y, x]");
    VolumeInfo info;
    info.dims = {int64_t(a.shape(2)), int64_t(a.shape(1)), int64_t(a.shape(0))};
    for (int64_t d : info.dims)
        if (d < 1)
            fail(ErrorCategory::Usage, "array of shape with a zero extent: nothing to convert");
    checkTriple(spacing, "spacing", true);
    checkTriple(origin, "origin", false);
    for (double x : direction)
        if (!std::isfinite(x)) fail(ErrorCategory::Usage, "affine: expected finite values");
    info.spacingMm = spacing;
    info.originMm = origin;
    info.direction = direction;
    info.dtype = arrayDType(a);
    info.source = str("numpy array ", a.shape(0), "x", a.shape(1), "x", a.shape(2), " (z, y, x)");
    info.name = "numpy array";
    info.format = "numpy";
    return info;
}

/// Runs a conversion with the GIL released, Ctrl-C interrupting it (nothing left behind), and
/// @p progress called with the GIL held; an exception it raises ends the conversion and
/// reaches the caller.
void runConversion(VolumeSource& source, const std::string& output, const cli::Args& a,
                   const std::function<void(double)>& progress) {
    ConvertOptions o = cli::convertOptions(a, source);
    std::optional<py::error_already_set> raised;
    if (progress)
        o.progress = [&](double fraction) {
            py::gil_scoped_acquire gil;
            if (raised) return;
            try {
                progress(fraction);
            } catch (py::error_already_set& e) {
                raised = std::move(e);
                requestInterrupt();  // ends the conversion at its next check
            }
        };
    try {
        py::gil_scoped_release release;
        InterruptScope interrupts;
        convertToStore(source, output, o);
    } catch (const Error& e) {
        if (raised) throw std::move(*raised);
        throw;
    }
    if (raised) throw std::move(*raised);
}

void convertPaths(const std::vector<std::string>& inputs, const std::string& output,
                  const Options& options, const std::function<void(double)>& progress) {
    std::vector<std::string> positional = inputs;
    Options all = options;
    all["output"] = output;
    const cli::Args a = parseOptions("convert", positional, all);
    std::unique_ptr<VolumeSource> source;
    {
        py::gil_scoped_release release;
        source = cli::openScan(a.positional, a);
    }
    runConversion(*source, output, a, progress);
}

void convertArray(py::array array, const std::string& output, const std::array<double, 3>& spacing,
                  const std::array<double, 3>& origin, const std::array<double, 9>& direction,
                  const Options& options, const std::function<void(double)>& progress) {
    Options all = options;
    all["output"] = output;
    const cli::Args a = parseOptions("convert", {"numpy-array"}, all);
    array = py::array::ensure(array, py::array::c_style);
    if (!array) fail(ErrorCategory::Usage, "array: cannot be made C-contiguous");
    VolumeInfo info = arrayInfo(array, spacing, origin, direction);
    applyModality(info, a.getOr("modality", ""));
    ArraySource source(array, std::move(info));
    runConversion(source, output, a, progress);
}

/// A float vector handed to numpy without a copy.
py::array_t<float> toNumpy(std::vector<float>&& v, std::vector<py::ssize_t> shape) {
    auto* owned = new std::vector<float>(std::move(v));
    py::capsule free(owned, [](void* p) { delete static_cast<std::vector<float>*>(p); });
    return py::array_t<float>(shape, owned->data(), free);
}

struct Store {
    std::shared_ptr<store::StoreReader> reader;

    explicit Store(const std::string& path) : reader(std::make_shared<store::StoreReader>(path)) {}
    const store::StoreManifest& manifest() const { return reader->manifest(); }
    const store::LevelInfo& levelInfo(int level) const {
        const auto& levels = manifest().levels;
        if (level < 0 || size_t(level) >= levels.size())
            fail(ErrorCategory::Usage, reader->folder().string(), ": level ", level,
                 " (the store has levels 0..", levels.size() - 1, ")");
        return levels[size_t(level)];
    }
    std::array<int64_t, 3> dims(int level) const { return levelInfo(level).layout.dims; }

    py::array_t<float> level(int l) {
        const auto d = dims(l);
        std::vector<float> v;
        {
            py::gil_scoped_release release;
            v = reader->readLevel(l, store::Channel::Density);
        }
        return toNumpy(std::move(v), {d[2], d[1], d[0]});
    }

    py::array_t<float> region(int l, const std::array<int64_t, 3>& lo,
                              const std::array<int64_t, 3>& hi) {
        const auto d = dims(l);
        for (int a = 0; a < 3; ++a)
            if (lo[size_t(a)] < 0 || hi[size_t(a)] > d[size_t(a)] || lo[size_t(a)] >= hi[size_t(a)])
                fail(ErrorCategory::Usage, reader->folder().string(), ": region (", lo[0], ", ",
                     lo[1], ", ", lo[2], ")..(", hi[0], ", ", hi[1], ", ", hi[2],
                     ") is empty or outside level ", l, "'s ", d[0], "x", d[1], "x", d[2],
                     " voxels");
        std::vector<float> out;
        {
            py::gil_scoped_release release;
            out = readRegion(l, lo, hi);
        }
        return toNumpy(std::move(out), {hi[2] - lo[2], hi[1] - lo[1], hi[0] - lo[0]});
    }

    /// The bricks that meet the box, each read once and copied into place.
    std::vector<float> readRegion(int l, const std::array<int64_t, 3>& lo,
                                  const std::array<int64_t, 3>& hi) {
        const int64_t b = manifest().brickSize;
        const std::array<int64_t, 3> n{hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]};
        std::vector<float> out(size_t(n[0] * n[1] * n[2])), brick;
        for (int64_t bz = lo[2] / b; bz <= (hi[2] - 1) / b; ++bz)
            for (int64_t by = lo[1] / b; by <= (hi[1] - 1) / b; ++by)
                for (int64_t bx = lo[0] / b; bx <= (hi[0] - 1) / b; ++bx) {
                    const store::Index3 index{bx, by, bz};
                    reader->readBrick(l, store::Channel::Density, index, brick);
                    copyBrick(l, index, brick, lo, hi, out);
                }
        return out;
    }

    void copyBrick(int l, const store::Index3& index, const std::vector<float>& brick,
                   const std::array<int64_t, 3>& lo, const std::array<int64_t, 3>& hi,
                   std::vector<float>& out) const {
        const int64_t b = manifest().brickSize;
        const store::Index3 e = store::brickExtent(levelInfo(l).layout, int(b), index);
        const std::array<int64_t, 3> o{index[0] * b, index[1] * b, index[2] * b};
        const int64_t nx = hi[0] - lo[0], ny = hi[1] - lo[1];
        const int64_t x0 = std::max(lo[0], o[0]), x1 = std::min(hi[0], o[0] + e[0]);
        for (int64_t z = std::max(lo[2], o[2]); z < std::min(hi[2], o[2] + e[2]); ++z)
            for (int64_t y = std::max(lo[1], o[1]); y < std::min(hi[1], o[1] + e[1]); ++y) {
                const float* src =
                    brick.data() + ((z - o[2]) * e[1] + (y - o[1])) * e[0] + (x0 - o[0]);
                float* dst = out.data() + ((z - lo[2]) * ny + (y - lo[1])) * nx + (x0 - lo[0]);
                std::copy(src, src + (x1 - x0), dst);
            }
    }

    py::list bricks(int l) const {
        const auto& layout = levelInfo(l).layout;
        py::list out;
        for (int64_t z = 0; z < layout.bricks[2]; ++z)
            for (int64_t y = 0; y < layout.bricks[1]; ++y)
                for (int64_t x = 0; x < layout.bricks[0]; ++x) {
                    const store::BrickSummary s = reader->brickSummary(l, {x, y, z});
                    py::dict d;
                    d["index"] = py::make_tuple(x, y, z);
                    d["empty"] = s.empty;
                    d["density_range"] = py::make_tuple(s.densityMin, s.densityMax);
                    d["gradient_magnitude_range"] =
                        py::make_tuple(s.gradientMagnitudeMin, s.gradientMagnitudeMax);
                    out.append(d);
                }
        return out;
    }
};

/// A renderer prepared for one store, TF and set of scene options, as `volcast render` makes it.
struct PyRenderer {
    Store store;
    cli::Args args;
    RenderSettings settings;
    TransferFunction tf;
    std::unique_ptr<vk::Context> context;
    std::unique_ptr<Renderer> renderer;

    /// @p transfer: none for the command line's built-in CT TF.
    PyRenderer(Store s, const std::optional<TransferFunction>& transfer, const Options& options)
        : store(std::move(s)),
          args(parseOptions("render", {store.reader->folder().string()}, withOutput(options))),
          settings(cli::renderSettings(args, store.manifest())),
          tf(transfer ? *transfer : cli::sceneTransferFunction(args)) {
        py::gil_scoped_release release;
        context = cli::sceneContext(args);
        renderer = cli::sceneRenderer(args, context.get(), *store.reader, tf, settings);
    }

    static Options withOutput(Options o) {
        o["output"] = "python";  // render requires -o; the image goes to Python instead
        return o;
    }

    std::pair<py::array_t<float>, std::string> render(const std::optional<Camera>& camera) {
        const Camera& c = camera ? *camera : settings.camera;
        RenderStats st;
        Image image;
        {
            py::gil_scoped_release release;
            image = renderer->render(c, &st);
            checkFinite(image, "the rendered image");
        }
        RenderSettings s = settings;
        s.camera = c;
        nlohmann::json j = cli::statsJson(st, s);
        cli::addSamplingJson(j, st, s, store.manifest(), tf);
        return {toNumpy(std::move(image.rgba), {image.height, image.width, 4}), j.dump()};
    }

    void setTransferFunction(const TransferFunction& transfer) {
        py::gil_scoped_release release;
        tf = transfer;
        if (auto* v = dynamic_cast<vk::VolumeRenderer*>(renderer.get()))
            v->setTransferFunction(tf);
        else
            renderer = cli::sceneRenderer(args, context.get(), *store.reader, tf, settings);
    }
};

/// @p v as text that parses back to the same double.
std::string exact(double v) {
    std::ostringstream os;
    os.precision(17);
    os << v;
    return os.str();
}

Camera orbit(const Store& store, double azimuth, double elevation, double zoom) {
    const Options o{
        {"azimuth", exact(azimuth)}, {"elevation", exact(elevation)}, {"zoom", exact(zoom)}};
    const cli::Args a = parseOptions("render", {"store"}, PyRenderer::withOutput(o));
    return cli::renderSettings(a, store.manifest()).camera;
}

Vec3d vec3(const std::array<double, 3>& v) {
    return {v[0], v[1], v[2]};
}
std::array<double, 3> array3(const Vec3d& v) {
    return {v[0], v[1], v[2]};
}

}  // namespace

PYBIND11_MODULE(_volcast, m) {
    m.doc() = "volcast's C++ core; use the volcast package.";
    setVerbosity(Verbosity::Quiet);  // a library: no progress bars or summaries on stderr

    static py::exception<Error> error(m, "Error", PyExc_RuntimeError);
    py::register_exception_translator([](std::exception_ptr p) {
        try {
            if (p) std::rethrow_exception(p);
        } catch (const Error& e) {
            if (e.category() == ErrorCategory::Interrupted) {
                PyErr_SetString(PyExc_KeyboardInterrupt, e.what());
                return;
            }
            py::object type = py::reinterpret_borrow<py::object>(error.ptr());
            py::object instance = type(e.what());
            instance.attr("category") = toString(e.category());
            PyErr_SetObject(error.ptr(), instance.ptr());
        }
    });

    m.def("version", [] { return std::string(version()); });
    m.def("option_names", &optionNames, py::arg("command"));
    m.def("convert_paths", &convertPaths, py::arg("inputs"), py::arg("output"), py::arg("options"),
          py::arg("progress"));
    m.def("convert_array", &convertArray, py::arg("array"), py::arg("output"), py::arg("spacing"),
          py::arg("origin"), py::arg("direction"), py::arg("options"), py::arg("progress"));

    py::class_<Store>(m, "Store")
        .def(py::init<const std::string&>(), py::arg("path"))
        .def_property_readonly("path", [](const Store& s) { return s.reader->folder().string(); })
        .def("manifest_json",
             [](const Store& s) { return store::manifestJson(s.manifest(), true); })
        .def_property_readonly("levels", [](const Store& s) { return s.manifest().levels.size(); })
        .def_property_readonly("brick_size", [](const Store& s) { return s.manifest().brickSize; })
        .def("dims", &Store::dims, py::arg("level"))
        .def("level", &Store::level, py::arg("level"))
        .def("region", &Store::region, py::arg("level"), py::arg("lo"), py::arg("hi"))
        .def("bricks", &Store::bricks, py::arg("level"));

    py::class_<TransferFunction>(m, "TransferFunction")
        .def_static("parse", &parseTransferFunction, py::arg("json"), py::arg("source"))
        .def_static(
            "load", [](const std::string& p) { return loadTransferFunction(p); }, py::arg("path"))
        .def_property_readonly("kind", [](const TransferFunction& t) { return toString(t.kind); })
        .def_property_readonly("json", [](const TransferFunction& t) { return toJson(t); });

    py::class_<Camera>(m, "Camera")
        .def(py::init([](const std::array<double, 3>& eye, const std::array<double, 3>& target,
                         const std::array<double, 3>& up, double fov, double width) {
                 Camera c;
                 c.eye = vec3(eye), c.target = vec3(target), c.up = vec3(up);
                 c.fovYDeg = fov, c.orthographicWidth = width;
                 return parseCamera(toJson(c), "Camera(...)");  // the JSON form's checks
             }),
             py::arg("eye"), py::arg("target"), py::arg("up"), py::arg("fov_y_deg"),
             py::arg("orthographic_width"))
        .def_static("parse", &parseCamera, py::arg("json"), py::arg("source"))
        .def_static("orbit", &orbit, py::arg("store"), py::arg("azimuth"), py::arg("elevation"),
                    py::arg("zoom"))
        .def_property_readonly("eye", [](const Camera& c) { return array3(c.eye); })
        .def_property_readonly("target", [](const Camera& c) { return array3(c.target); })
        .def_property_readonly("up", [](const Camera& c) { return array3(c.up); })
        .def_property_readonly("fov_y_deg", [](const Camera& c) { return c.fovYDeg; })
        .def_property_readonly("orthographic_width",
                               [](const Camera& c) { return c.orthographicWidth; })
        .def_property_readonly("json", [](const Camera& c) { return toJson(c); });

    py::class_<PyRenderer>(m, "Renderer")
        .def(py::init<Store, const std::optional<TransferFunction>&, const Options&>(),
             py::arg("store"), py::arg("tf"), py::arg("options"))
        .def("render", &PyRenderer::render, py::arg("camera"))
        .def("set_transfer_function", &PyRenderer::setTransferFunction, py::arg("tf"));
}
