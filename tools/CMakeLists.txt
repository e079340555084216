# The `isowave` command-line tool: info, render, bench, serve and token.
find_package(PkgConfig REQUIRED)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 CONFIG REQUIRED)

add_library(iso_image_io STATIC isowave/image_io.cpp)
add_library(iso::image_io ALIAS iso_image_io)
target_include_directories(iso_image_io PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(iso_image_io PUBLIC iso::renderer PRIVATE ZLIB::ZLIB PkgConfig::TURBOJPEG)
iso_set_warnings(iso_image_io)
iso_enable_sanitizers(iso_image_io)

# The looking-inside flags (clip, crop, colouring): a library of their own so that iso_tool_tests can link them.
add_library(iso_cli_flags STATIC isowave/look_flags.cpp)
add_library(iso::cli_flags ALIAS iso_cli_flags)
target_include_directories(iso_cli_flags PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(iso_cli_flags PUBLIC iso::renderer CLI11::CLI11)
iso_set_warnings(iso_cli_flags)
iso_enable_sanitizers(iso_cli_flags)

# The options the subcommands share (loading, building, the camera), and `bench`'s sweep with its writers:
# libraries of their own so that iso_tool_tests can run a small sweep and read what it writes.
add_library(iso_cli_common STATIC isowave/cli_common.cpp isowave/render_setup.cpp)
add_library(iso::cli_common ALIAS iso_cli_common)
target_include_directories(iso_cli_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(iso_cli_common PUBLIC iso::renderer CLI11::CLI11)
iso_set_warnings(iso_cli_common)
iso_enable_sanitizers(iso_cli_common)

add_library(iso_bench STATIC isowave/bench_sweep.cpp isowave/bench_report.cpp)
add_library(iso::bench ALIAS iso_bench)
target_link_libraries(iso_bench PUBLIC iso::cli_common PRIVATE nlohmann_json::nlohmann_json)
iso_set_warnings(iso_bench)
iso_enable_sanitizers(iso_bench)

add_executable(isowave
  isowave/main.cpp
  isowave/cmd_info.cpp
  isowave/cmd_render.cpp
  isowave/cmd_bench.cpp
  isowave/cmd_serve.cpp
  isowave/cmd_token.cpp)
target_compile_definitions(isowave PRIVATE ISO_HAVE_BENCH)
target_link_libraries(isowave PRIVATE iso::renderer iso::image_io iso::cli_common iso::bench nlohmann_json::nlohmann_json)
target_link_libraries(isowave PRIVATE CLI11::CLI11 iso::cli_flags iso::server iso::cuda)
iso_set_warnings(isowave)
iso_enable_sanitizers(isowave)
set_target_properties(isowave PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
