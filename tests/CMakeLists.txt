find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(volcast_tests
    unit/TestCore.cpp
    unit/TestGradient.cpp
    unit/TestRawReaders.cpp
    unit/TestNifti.cpp
    unit/TestTiff.cpp
    unit/TestHdf5.cpp
    unit/TestDicom.cpp
    unit/TestDicom4D.cpp
    unit/TestStore.cpp
    unit/TestIntegrity.cpp
    unit/TestLeafFile.cpp
    unit/TestTransferFunction.cpp
    unit/TestReference.cpp
    unit/TestCamera.cpp
    unit/TestShaderLayout.cpp
    integration/TestConvert.cpp
    integration/TestVulkan.cpp
    integration/TestStreaming.cpp
    integration/TestStability.cpp
    integration/TestBench.cpp
    integration/TestViewer.cpp
    integration/TestPhysicalUnits.cpp
    integration/TestAccuracy.cpp
    unit/TestStreamingParts.cpp
    unit/TestBrickStreamer.cpp
    unit/TestCurveEditor.cpp)
target_link_libraries(volcast_tests PRIVATE volcast::volcast volcast::warnings
    GTest::gtest GTest::gmock GTest::gtest_main ZLIB::ZLIB TBB::tbb gdcmMSFF volcast_nifti
    OpenVDB::openvdb TIFF::TIFF PkgConfig::HDF5)
target_include_directories(volcast_tests PRIVATE ${GDCM_INCLUDE_DIRS})
target_include_directories(volcast_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(volcast_tests PRIVATE VOLCAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    VOLCAST_BINARY="$<TARGET_FILE:volcast>"
    VOLCAST_SHADER_REFLECTION="${VOLCAST_SHADER_DIR}/raycast.reflection.txt")
target_include_directories(volcast_tests PRIVATE ${PROJECT_SOURCE_DIR}/shaders)
add_dependencies(volcast_tests volcast)
# The split conversion, run by mpirun as users run it.
if(VOLCAST_MPI)
    target_sources(volcast_tests PRIVATE integration/TestMpiConvert.cpp)
    target_compile_definitions(volcast_tests PRIVATE VOLCAST_MPIEXEC="${MPIEXEC_EXECUTABLE}")
endif()
# One label per test: `slow` takes more than about 5 s on 2 cores; of the others, `gpu` renders
# on a Vulkan device (lavapipe in CI) and `unit` does not. `ctest -LE slow` is the fast subset,
# `ctest -L unit` the fast tests that need no GPU. (gtest_discover_tests loses a list value in
# PROPERTIES, so a test cannot carry two labels.) Suites are gpu as a whole; slow tests are named.
set(GPU_SUITES "Vulkan.*:Streaming.*:Stability.*:PhysicalUnits.*:RealScans.*:RelativeTransferFunctions.*:Viewer.*:Bench.*:Sweep.*")
set(SLOW "Demo.*:MpiConvert.DicomSeriesIsTheSingleProcessStore:Dicom.DamagedSiemensFilesNeverAbort:ConvertCli.MemoryIsBoundedByTheChunkSlabNotTheScan:Dicom.MemoryIsBoundedBySlabsNotSlices:RealScans.*:Streaming.ImageDoesNotDependOnTheAtlasBudget:Streaming.ASingleSlotStillGivesTheExactImage:Vulkan.EveryTransferFunctionKindMatchesTheReference:PhysicalUnits.BallOpacityIsItsChordOverTheUnitFromEveryDirection")
function(discover filter labels)
    gtest_discover_tests(volcast_tests TEST_FILTER "${filter}" DISCOVERY_TIMEOUT 60
        PROPERTIES TIMEOUT 300 LABELS "${labels}")
endfunction()
discover("${GPU_SUITES}-${SLOW}" gpu)
discover("*-${GPU_SUITES}:${SLOW}" unit)
discover("${SLOW}" slow)

# Another project builds against the installed tree with find_package(volcast).
add_test(NAME Consumer.BuildsAndRendersAgainstTheInstalledLibrary
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/consumer/run.sh ${PROJECT_BINARY_DIR}
            ${CMAKE_CURRENT_BINARY_DIR}/consumer)
set_tests_properties(Consumer.BuildsAndRendersAgainstTheInstalledLibrary PROPERTIES
    LABELS slow TIMEOUT 600)

# The Python module (pytest), one test per file: the built package and the volcast binary it
# is compared with. Data tests find ../shared/data as the C++ ones do (VOLCAST_DATA).
file(GLOB PYTHON_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/test_*.py)
foreach(file ${PYTHON_TESTS})
    get_filename_component(name ${file} NAME_WE)
    add_test(NAME Python.${name}
        COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${file})
    set_tests_properties(Python.${name} PROPERTIES LABELS gpu TIMEOUT 300
        ENVIRONMENT "PYTHONPATH=${PROJECT_BINARY_DIR}/python;VOLCAST_BIN=$<TARGET_FILE:volcast>;VOLCAST_SOURCE_DIR=${PROJECT_SOURCE_DIR}")
endforeach()
