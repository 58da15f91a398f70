find_package(GTest REQUIRED)
include(GoogleTest)

add_executable(volcast_tests
    unit/TestCore.cpp
    unit/TestGradient.cpp
    unit/TestRawReaders.cpp
    unit/TestDicom.cpp
    unit/TestStore.cpp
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
target_link_libraries(volcast_tests PRIVATE volcast::converters volcast::synth volcast::study volcast::reference
    volcast::vk volcast::warnings
    GTest::gtest GTest::gmock GTest::gtest_main ZLIB::ZLIB TBB::tbb gdcmMSFF)
target_include_directories(volcast_tests PRIVATE ${GDCM_INCLUDE_DIRS})
target_include_directories(volcast_tests PRIVATE ${PROJECT_SOURCE_DIR}/tests)
target_compile_definitions(volcast_tests PRIVATE VOLCAST_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    VOLCAST_BINARY="$<TARGET_FILE:volcast>"
    VOLCAST_SHADER_REFLECTION="${VOLCAST_SHADER_DIR}/raycast.reflection.txt")
target_include_directories(volcast_tests PRIVATE ${PROJECT_SOURCE_DIR}/shaders)
add_dependencies(volcast_tests volcast)
gtest_discover_tests(volcast_tests DISCOVERY_TIMEOUT 60 PROPERTIES TIMEOUT 300)
