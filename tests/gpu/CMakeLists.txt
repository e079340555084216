# The CUDA backend on a GPU (label gpu): parity with the CPU backend and benchmarks. They build everywhere (without
# nvcc, iso::cuda says why there is no backend) and skip with the reason where there is no device; `ctest -LE gpu`
# is CI's selection. On a GPU machine they run prebuilt: tests/gpu/stage.sh here, then tests/gpu/run.sh --prebuilt.
add_executable(iso_gpu_tests gpu_parity_test.cpp ../support/test_support.cpp ../support/golden_cases.cpp)
target_include_directories(iso_gpu_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(iso_gpu_tests PRIVATE iso::cuda iso::renderer GTest::gtest GTest::gtest_main ZLIB::ZLIB
                      nlohmann_json::nlohmann_json)
target_compile_definitions(iso_gpu_tests PRIVATE ISO_SHARED_DIR="${ISO_SHARED_DIR}")
iso_set_warnings(iso_gpu_tests)
iso_enable_sanitizers(iso_gpu_tests)
gtest_discover_tests(iso_gpu_tests PROPERTIES LABELS "gpu" TIMEOUT 600 SKIP_REGULAR_EXPRESSION "${ISO_GTEST_SKIPPED}"
                     DISCOVERY_TIMEOUT 60)

# The same tests against the backend built with --fmad=false (built on request: tests/gpu/stage.sh), so that on a
# GPU a parity failure can be told apart from FMA contraction differences between g++ and nvcc.
if(TARGET iso_cuda_nofma)
  add_executable(iso_gpu_tests_nofma EXCLUDE_FROM_ALL gpu_parity_test.cpp ../support/test_support.cpp
                 ../support/golden_cases.cpp)
  target_include_directories(iso_gpu_tests_nofma PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
  target_link_libraries(iso_gpu_tests_nofma PRIVATE iso_cuda_nofma iso::renderer GTest::gtest GTest::gtest_main
                        ZLIB::ZLIB nlohmann_json::nlohmann_json)
  target_compile_definitions(iso_gpu_tests_nofma PRIVATE ISO_SHARED_DIR="${ISO_SHARED_DIR}")
  iso_set_warnings(iso_gpu_tests_nofma)
endif()

add_executable(iso_gpu_bench gpu_bench.cpp)
target_link_libraries(iso_gpu_bench PRIVATE iso::cuda iso::renderer nlohmann_json::nlohmann_json)
iso_set_warnings(iso_gpu_bench)
iso_enable_sanitizers(iso_gpu_bench)

# tests/gpu/stage.sh: the binaries run under compute-sanitizer and ncu carry their own libstdc++ and libgcc, so
# the tools' injected libraries can load the (maybe newer) libstdc++ of the GPU machine's image beside them.
option(ISO_GPU_TESTS_STATIC_LIBSTDCXX "Link the GPU test and benchmark binaries with -static-libstdc++" OFF)
if(ISO_GPU_TESTS_STATIC_LIBSTDCXX)
  foreach(t iso_gpu_tests iso_gpu_bench iso_gpu_tests_nofma)
    if(TARGET ${t})
      target_link_options(${t} PRIVATE -static-libstdc++ -static-libgcc)
    endif()
  endforeach()
endif()
