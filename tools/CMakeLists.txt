# The `isowave` command-line tool: info, render, bench, serve and token.
find_package(PkgConfig REQUIRED)
pkg_check_modules(TURBOJPEG REQUIRED IMPORTED_TARGET libturbojpeg)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 CONFIG REQUIRED)

# One static library of the tool's, NAME with its alias iso::SHORT: SOURCES, linked PUBLIC / PRIVATE, with the
# project's warnings and sanitizers. INCLUDE_SELF puts this folder on its users' include path.
function(iso_tool_library name short)
  cmake_parse_arguments(L "INCLUDE_SELF" "" "SOURCES;PUBLIC;PRIVATE" ${ARGN})
  add_library(${name} STATIC ${L_SOURCES})
  add_library(iso::${short} ALIAS ${name})
  if(L_INCLUDE_SELF)
    target_include_directories(${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  endif()
  target_link_libraries(${name} PUBLIC ${L_PUBLIC} PRIVATE ${L_PRIVATE})
  iso_set_warnings(${name})
  iso_enable_sanitizers(${name})
endfunction()

iso_tool_library(iso_image_io image_io INCLUDE_SELF SOURCES isowave/image_io.cpp
                 PUBLIC iso::renderer PRIVATE ZLIB::ZLIB PkgConfig::TURBOJPEG)

# The looking-inside flags (clip, crop, colouring): a library of their own so that iso_tool_tests can link them.
iso_tool_library(iso_cli_flags cli_flags INCLUDE_SELF SOURCES isowave/look_flags.cpp PUBLIC iso::renderer CLI11::CLI11)

# The options the subcommands share (loading, building, the camera), and `bench`'s sweep with its writers:
# libraries of their own so that iso_tool_tests can run a small sweep and read what it writes.
iso_tool_library(iso_cli_common cli_common INCLUDE_SELF SOURCES isowave/cli_common.cpp isowave/render_setup.cpp
                 PUBLIC iso::renderer CLI11::CLI11)
iso_tool_library(iso_bench bench SOURCES isowave/bench_sweep.cpp isowave/bench_report.cpp
                 PUBLIC iso::cli_common PRIVATE nlohmann_json::nlohmann_json)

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
