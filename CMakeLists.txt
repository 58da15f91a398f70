cmake_minimum_required(VERSION 3.25)
project(volcast VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

# Release builds: -O3 (the bricking loops rely on vectorised reductions), with debug info.
set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O3 -g -DNDEBUG" CACHE STRING "" FORCE)

option(VOLCAST_WERROR "Treat warnings as errors" OFF)
option(VOLCAST_BUILD_TESTS "Build the GoogleTest suites" ON)
option(VOLCAST_FUZZ "Build the libFuzzer targets (clang; preset fuzz)" OFF)

# --- dependencies (Debian 12 packages; tools/setup.sh installs them) -----------------------
# TBB's config package must come before OpenVDB, or CMake reports a half-defined export set.
find_package(TBB CONFIG REQUIRED)
# Debian ships FindOpenVDB.cmake (no config package) in this folder.
list(APPEND CMAKE_MODULE_PATH "/usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/OpenVDB")
find_package(OpenVDB REQUIRED)
find_package(ZLIB REQUIRED)
find_package(nlohmann_json 3 CONFIG REQUIRED)
find_package(Threads REQUIRED)
find_package(Vulkan REQUIRED COMPONENTS glslangValidator)
# GDCM_LIBRARIES is empty on Debian: link the imported targets (gdcmMSFF brings the rest).
find_package(GDCM REQUIRED)
find_package(OpenImageIO CONFIG REQUIRED)
# The viewer's window and overlay (Debian libglfw3-dev, libimgui-dev with its GLFW and Vulkan
# backends in libimgui.a).
find_package(PkgConfig REQUIRED)
pkg_check_modules(GLFW3 REQUIRED IMPORTED_TARGET glfw3)
pkg_check_modules(IMGUI REQUIRED IMPORTED_TARGET imgui)
# Debian's OpenImageIO target lists /usr/include/opencv4, which does not exist and breaks
# generation: keep only the include folders that exist.
foreach(prop INTERFACE_INCLUDE_DIRECTORIES INTERFACE_SYSTEM_INCLUDE_DIRECTORIES)
    get_target_property(dirs OpenImageIO::OpenImageIO ${prop})
    if(dirs)
        list(FILTER dirs EXCLUDE REGEX "opencv4")
        set_target_properties(OpenImageIO::OpenImageIO PROPERTIES ${prop} "${dirs}")
    endif()
endforeach()

# --- warnings ---------------------------------------------------------------------------------
add_library(volcast_warnings INTERFACE)
# -Wno-restrict: GCC 12 at -O3 reports std::string concatenation as overlapping memcpy
# (GCC bug 105651), a false positive all over the standard library.
target_compile_options(volcast_warnings INTERFACE -Wall -Wextra -Wpedantic
    $<$<CXX_COMPILER_ID:GNU>:-Wno-restrict>
    $<$<BOOL:${VOLCAST_WERROR}>:-Werror>)
add_library(volcast::warnings ALIAS volcast_warnings)

function(volcast_module name)
    cmake_parse_arguments(M "" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
    add_library(volcast_${name} STATIC ${M_SOURCES})
    add_library(volcast::${name} ALIAS volcast_${name})
    target_include_directories(volcast_${name} PUBLIC ${PROJECT_SOURCE_DIR}/src ${PROJECT_SOURCE_DIR})
    target_link_libraries(volcast_${name} PUBLIC ${M_PUBLIC} PRIVATE volcast::warnings ${M_PRIVATE})
endfunction()

# --- modules: scan -> converter -> brick store -> ... ------------------------------------------
volcast_module(core
    SOURCES src/core/Error.cpp src/core/Log.cpp src/core/Progress.cpp src/core/System.cpp
            src/core/OutputPath.cpp
    PUBLIC Threads::Threads)

volcast_module(classify
    SOURCES src/classify/Gradient.cpp src/classify/TransferFunction.cpp src/classify/CurveEditor.cpp
    PUBLIC volcast::core nlohmann_json::nlohmann_json)

# The only module that includes OpenVDB (a TU with openvdb.h costs ~10 s and 0.6 GB to compile).
volcast_module(volume
    SOURCES src/volume/StoreSchema.cpp src/volume/Manifest.cpp src/volume/StoreWriter.cpp
            src/volume/StoreReader.cpp src/volume/BrickStats.cpp
            src/volume/VdbFile.cpp
            src/volume/Histogram2D.cpp src/volume/MagnitudeHistogram.cpp
    PUBLIC volcast::core nlohmann_json::nlohmann_json
    PRIVATE OpenVDB::openvdb TBB::tbb)
target_precompile_headers(volcast_volume PRIVATE src/volume/OpenVdbPch.h)
set_source_files_properties(src/volume/BrickStats.cpp PROPERTIES
    COMPILE_OPTIONS "-ffinite-math-only;-fno-signed-zeros" SKIP_PRECOMPILE_HEADERS ON)

# Camera, render settings, geometry and images: shared by the Vulkan path and the reference.
volcast_module(render
    SOURCES src/render/Camera.cpp src/render/RenderSettings.cpp src/render/Geometry.cpp
            src/render/Image.cpp src/render/StoreTransferFunction.cpp
    PUBLIC volcast::core volcast::classify volcast::volume nlohmann_json::nlohmann_json
    PRIVATE ${CMAKE_DL_LIBS})
# Image files go through OpenImageIO in a module loaded on first use (src/render/ImageCodec.h):
# linked into every binary, its ~260 shared libraries cost each process ~0.2 s at start-up.
add_library(volcast_imageio MODULE src/render/ImageCodec.cpp)
target_include_directories(volcast_imageio PRIVATE ${PROJECT_SOURCE_DIR}/src)
target_link_libraries(volcast_imageio PRIVATE OpenImageIO::OpenImageIO volcast::warnings)
set_target_properties(volcast_imageio PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}
    CXX_VISIBILITY_PRESET hidden)
target_compile_definitions(volcast_render PRIVATE VOLCAST_MODULE_DIR="${PROJECT_BINARY_DIR}")
add_dependencies(volcast_render volcast_imageio)

# Brick streaming without a GPU: level of detail, page planning, atlas layout and slots, the
# host brick cache, slot filling, the skip map. Backends implement stream::AtlasBackend.
volcast_module(stream
    SOURCES src/stream/Lod.cpp src/stream/PagePlan.cpp src/stream/AtlasLayout.cpp
            src/stream/AtlasSlots.cpp src/stream/BrickCache.cpp src/stream/SlotFill.cpp
            src/stream/SkipMap.cpp src/stream/BrickStreamer.cpp
    PUBLIC volcast::volume volcast::classify volcast::render
    PRIVATE TBB::tbb)
target_include_directories(volcast_stream PRIVATE ${PROJECT_SOURCE_DIR}/shaders)

# The oracle: an independent double-precision CPU ray caster over the original voxels.
volcast_module(reference
    SOURCES src/reference/ReferenceRenderer.cpp
    PUBLIC volcast::volume volcast::classify volcast::render volcast::stream
    PRIVATE TBB::tbb)

# Shaders compile at build time into SPIR-V arrays in a header: nothing is read at run time.
set(VOLCAST_SHADER_DIR ${CMAKE_BINARY_DIR}/shaders)
file(MAKE_DIRECTORY ${VOLCAST_SHADER_DIR})
add_custom_command(
    OUTPUT ${VOLCAST_SHADER_DIR}/raycast.spv.h
    COMMAND Vulkan::glslangValidator -V --target-env vulkan1.2 -I${PROJECT_SOURCE_DIR}/shaders
            --vn spv_raycast -o ${VOLCAST_SHADER_DIR}/raycast.spv.h
            ${PROJECT_SOURCE_DIR}/shaders/raycast.comp
    DEPENDS shaders/raycast.comp shaders/include/Shared.h
    COMMENT "Compiling shaders/raycast.comp")
# The compiler's own view of the uniform block layout, checked against the C++ struct by
# tests/unit/TestShaderLayout.cpp.
add_custom_command(
    OUTPUT ${VOLCAST_SHADER_DIR}/raycast.reflection.txt
    COMMAND Vulkan::glslangValidator -V --target-env vulkan1.2 -I${PROJECT_SOURCE_DIR}/shaders -q
            -o ${VOLCAST_SHADER_DIR}/raycast.reflect.spv ${PROJECT_SOURCE_DIR}/shaders/raycast.comp
            > ${VOLCAST_SHADER_DIR}/raycast.reflection.txt
    DEPENDS shaders/raycast.comp shaders/include/Shared.h
    COMMENT "Reflecting shaders/raycast.comp")
add_custom_target(volcast_shaders DEPENDS ${VOLCAST_SHADER_DIR}/raycast.spv.h
    ${VOLCAST_SHADER_DIR}/raycast.reflection.txt)

# The only module that includes Vulkan.
volcast_module(vk
    SOURCES src/vk/VkContext.cpp src/vk/VkRenderer.cpp
    PUBLIC volcast::volume volcast::classify volcast::render volcast::stream Vulkan::Vulkan
    PRIVATE TBB::tbb)
target_include_directories(volcast_vk PRIVATE ${VOLCAST_SHADER_DIR} ${PROJECT_SOURCE_DIR}/shaders)
# Vulkan's idiom `VkXCreateInfo info{VK_STRUCTURE_TYPE_...}` value-initialises the rest.
target_compile_options(volcast_vk PRIVATE -Wno-missing-field-initializers)
add_dependencies(volcast_vk volcast_shaders)

volcast_module(converters
    SOURCES converters/DType.cpp converters/raw/RawReader.cpp converters/raw/MetaImage.cpp
            converters/raw/Nrrd.cpp converters/raw/RawNaming.cpp
            converters/Pipeline.cpp converters/Convert.cpp
            converters/dicom/DicomReader.cpp converters/dicom/DicomFile.cpp
    PUBLIC volcast::volume volcast::classify
    PRIVATE ZLIB::ZLIB TBB::tbb gdcmMSFF)
target_include_directories(volcast_converters PRIVATE ${GDCM_INCLUDE_DIRS})
# The bricking loops call sqrt on non-negative values and never read errno: without errno
# semantics the compiler can vectorise them.
set_source_files_properties(converters/Pipeline.cpp PROPERTIES COMPILE_OPTIONS "-fno-math-errno")

volcast_module(synth
    SOURCES src/synth/Phantom.cpp
    PUBLIC volcast::converters)

# Analyses behind the benchmarks: the estimator accuracy study, the run-time
# against error sweep.
volcast_module(study
    SOURCES src/study/EstimatorAccuracy.cpp src/study/Sweep.cpp
    PUBLIC volcast::classify volcast::render
    PRIVATE volcast::synth volcast::converters volcast::reference volcast::vk nlohmann_json::nlohmann_json)

# The viewer's one-click transfer-function presets, embedded from tools/tf/ (an installed
# binary has no source tree). Written only when the content changes.
set(VOLCAST_PRESETS ct-bone ct-skin-bone-thresholded ct-brain-2d mr-brain-curvature)
set(VOLCAST_PRESET_ENTRIES "")
foreach(preset ${VOLCAST_PRESETS})
    file(READ ${PROJECT_SOURCE_DIR}/tools/tf/${preset}.json json)
    string(APPEND VOLCAST_PRESET_ENTRIES "    {\"${preset}\", R\"volcast(${json})volcast\"},\n")
    set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/tools/tf/${preset}.json)
endforeach()
file(CONFIGURE OUTPUT ${CMAKE_BINARY_DIR}/generated/view/Presets.h @ONLY CONTENT
"// Generated by CMake from tools/tf/*.json: the viewer's transfer-function presets.
#pragma once
namespace volcast::view {
struct Preset {
    const char* name;
    const char* json;
};
inline constexpr Preset PRESETS[] = {
@VOLCAST_PRESET_ENTRIES@};
}  // namespace volcast::view
")

# The interactive viewer: a window around the same VolumeRenderer.
volcast_module(view
    SOURCES src/view/Viewer.cpp
    PUBLIC volcast::vk volcast::classify volcast::render
    PRIVATE volcast::volume PkgConfig::GLFW3 PkgConfig::IMGUI nlohmann_json::nlohmann_json)
# Vulkan's idiom `VkXCreateInfo info{VK_STRUCTURE_TYPE_...}` value-initialises the rest.
target_compile_options(volcast_view PRIVATE -Wno-missing-field-initializers)
target_include_directories(volcast_view PRIVATE ${CMAKE_BINARY_DIR}/generated)

# --- the one binary: volcast <command> -------------------------------------------------------
add_executable(volcast tools/volcast/main.cpp tools/volcast/Cli.cpp tools/volcast/Commands.cpp
    tools/volcast/Bench.cpp)
target_link_libraries(volcast PRIVATE volcast::converters volcast::synth volcast::study volcast::view volcast::reference
    volcast::vk volcast::warnings TBB::tbb)
target_compile_definitions(volcast PRIVATE VOLCAST_VERSION="${PROJECT_VERSION}"
    VOLCAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    VOLCAST_VALIDATION_DEFAULT=$<IF:$<CONFIG:Debug>,1,0>)

if(VOLCAST_BUILD_TESTS)
    enable_testing()
    add_subdirectory(tests)
endif()
if(VOLCAST_FUZZ)
    add_subdirectory(tests/fuzz)
endif()
