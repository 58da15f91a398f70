# libFuzzer targets (preset "fuzz": clang, ASan + UBSan; tools/fuzz.sh builds and runs them).
foreach(target FuzzRawHeaders FuzzJson FuzzDicom FuzzTiff)
    add_executable(${target} ${target}.cpp)
    target_link_libraries(${target} PRIVATE volcast::converters volcast::classify volcast::render
        volcast::store volcast::warnings)
    target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
    target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
