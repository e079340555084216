# GoogleTest suites, registered with ctest. Labels let a run pick or skip groups:
#   unit    fast, self-contained
#   data    reads ../shared/data or ../shared/golden
#   gpu     needs a CUDA device (tests/gpu; CI has no GPU, so `ctest -LE gpu` is the CI selection)
find_package(GTest REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
include(GoogleTest)

set(ISO_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "The shared folder with data/ and golden/")

file(GLOB ISO_RENDERER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/renderer/*_test.cpp)
add_executable(iso_renderer_tests ${ISO_RENDERER_TESTS} support/test_support.cpp support/golden_cases.cpp)
target_include_directories(iso_renderer_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(iso_renderer_tests PRIVATE iso::renderer GTest::gmock GTest::gtest GTest::gtest_main ZLIB::ZLIB
                      nlohmann_json::nlohmann_json)
target_compile_definitions(iso_renderer_tests PRIVATE ISO_SHARED_DIR="${ISO_SHARED_DIR}")
iso_set_warnings(iso_renderer_tests)
iso_enable_sanitizers(iso_renderer_tests)
# Skipped, not passed: a test that called GTEST_SKIP, and one that no longer exists when it runs (a golden case
# listed at build time whose ../shared is missing at run time runs 0 tests, which gtest reports as a pass).
# ctest lets this expression override the exit code, so it must never match a failed run: a failing test also
# prints "[  PASSED  ] 0 tests.", which is why the empty run is matched by its "0 tests from 0 test suites ran".
set(ISO_GTEST_SKIPPED "\\[  SKIPPED \\] 1 test|\\[==========\\] 0 tests from 0 test suites ran")
# Suites named Data* or Golden* (also as parameterised "Prefix/Golden*") read ../shared; the rest are unit tests.
gtest_discover_tests(iso_renderer_tests
  TEST_FILTER "-Data*:Golden*:*/Golden*"
  PROPERTIES LABELS "unit" TIMEOUT 300 SKIP_REGULAR_EXPRESSION "${ISO_GTEST_SKIPPED}"
  DISCOVERY_TIMEOUT 60)
gtest_discover_tests(iso_renderer_tests
  TEST_FILTER "Data*:Golden*:*/Golden*"
  TEST_SUFFIX ".data"
  PROPERTIES LABELS "data" TIMEOUT 600 SKIP_REGULAR_EXPRESSION "${ISO_GTEST_SKIPPED}"
  DISCOVERY_TIMEOUT 60)

if(TARGET isowave)
  # The command-line tool, end to end, on a synthetic field (no ../shared needed).
  add_test(NAME cli.info_synthetic COMMAND isowave info synth:sphere:32 --degree 3 --levels 2)
  set_tests_properties(cli.info_synthetic PROPERTIES LABELS "unit")
  # `bench` without --out must not overwrite the committed figures in bench/results.
  add_test(NAME cli.bench_default_out COMMAND isowave bench --help)
  set_tests_properties(cli.bench_default_out PROPERTIES LABELS "unit" PASS_REGULAR_EXPRESSION "--out TEXT=out/bench ")
  # `render --help` lists the looking-inside flags (tools/isowave/look_flags.cpp), in the order they are added.
  add_test(NAME cli.render_help_look_inside COMMAND isowave render --help)
  set_tests_properties(cli.render_help_look_inside PROPERTIES LABELS "unit" PASS_REGULAR_EXPRESSION
                       "--clip TEXT.*--crop TEXT.*--no-crop-cap.*--inside.*--color-by.*--colormap.*--color-range")
endif()

if(TARGET iso::image_io)
  # The tool's PNG/JPEG/.npy writers, read back with independent decoders (zlib, TurboJPEG); the looking-inside
  # flags; `bench`'s sweep on synthetic fields and its writers.
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(ISO_TEST_TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
  file(GLOB ISO_TOOL_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/tools/*_test.cpp)
  add_executable(iso_tool_tests ${ISO_TOOL_TESTS})
  target_link_libraries(iso_tool_tests PRIVATE iso::image_io iso::cli_flags iso::bench GTest::gmock GTest::gtest
                        GTest::gtest_main ZLIB::ZLIB PkgConfig::ISO_TEST_TURBOJPEG nlohmann_json::nlohmann_json)
  iso_set_warnings(iso_tool_tests)
  iso_enable_sanitizers(iso_tool_tests)
  gtest_discover_tests(iso_tool_tests PROPERTIES LABELS "unit" TIMEOUT 60 DISCOVERY_TIMEOUT 60)
endif()

# The wire protocol, the service and the GPU's tree residency have their own suites, one folder each.
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(web)
add_subdirectory(reliability)
add_subdirectory(deploy)
add_subdirectory(fuzz)
add_subdirectory(dicom)
add_subdirectory(cuda)
add_subdirectory(gpu)
