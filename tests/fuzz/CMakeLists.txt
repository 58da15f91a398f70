# libFuzzer targets (preset "fuzz": clang, ASan + UBSan; tools/fuzz.sh builds and runs them).
foreach(target FuzzRawHeaders FuzzJson FuzzDicom FuzzTiff FuzzHdf5)
    add_executable(${target} ${target}.cpp)
    target_link_libraries(${target} PRIVATE volcast::converters volcast::classify volcast::render
        volcast::store volcast::warnings)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_link_libraries(FuzzHdf5 PRIVATE PkgConfig::HDF5)
target_include_directories(FuzzHdf5 PRIVATE ${PROJECT_SOURCE_DIR}/tests)
