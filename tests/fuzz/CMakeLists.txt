# Fuzz targets (libFuzzer) for the parsers that read untrusted bytes: the wire protocol, the NRRD, NIfTI, raw and
# DICOM loaders, gzip input and the static file server's path rules. See README.md in this folder.
#
#   ISO_FUZZ=OFF (default, any compiler): each target is built with replay_main.cpp as `iso_fuzz_replay_<name>`
#     and ctest replays its seed corpus and its regression inputs (label unit).
#   ISO_FUZZ=ON (clang, with -DISO_SANITIZE=address,undefined): also `fuzz_<name>` linked with libFuzzer; the
#     libraries are compiled with -fsanitize=fuzzer-no-link so their code gives coverage. tests/fuzz/run.sh
#     builds the targets in build-asan/ (deploy/sanitize.sh configures it) and runs them.
option(ISO_FUZZ "Build the libFuzzer targets in tests/fuzz (clang only)" OFF)

set(ISO_FUZZ_TARGETS proto_message nrrd nifti raw_name gunzip dicom)
if(TARGET iso_server_core)
  list(APPEND ISO_FUZZ_TARGETS static_path)
endif()

function(iso_fuzz_link target name)
  target_include_directories(${target} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  if(name STREQUAL "static_path")
    target_link_libraries(${target} PRIVATE iso::server_core)
  elseif(name STREQUAL "proto_message")
    target_link_libraries(${target} PRIVATE iso::proto)
  else()
    target_link_libraries(${target} PRIVATE iso::renderer)
  endif()
  iso_set_warnings(${target})
  iso_enable_sanitizers(${target})
endfunction()

if(ISO_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
    message(FATAL_ERROR "ISO_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
  endif()
  if(NOT ISO_SANITIZE)
    message(WARNING "ISO_FUZZ without -DISO_SANITIZE=address,undefined finds crashes only, not memory errors")
  endif()
  # Coverage instrumentation for the code under test, only there (the sanitizers come from ISO_SANITIZE): the
  # same build runs the test suites (deploy/sanitize.sh), and coverage hooks in the ray caster's inner loops
  # would slow its live tests several times over for no fuzzing gain.
  set(iso_fuzzed_sources
    renderer src/volume.cpp src/volume_nrrd.cpp src/volume_nifti.cpp src/volume_raw.cpp src/volume_dicom.cpp
    src/dicom_series.cpp
    proto src/parse.cpp src/parse_look_inside.cpp src/common.cpp src/serialize.cpp
    server_core src/static_files.cpp src/service.cpp)
  foreach(item IN LISTS iso_fuzzed_sources)
    if(NOT item MATCHES "^src/")
      set(lib iso_${item})
    elseif(TARGET ${lib})
      get_target_property(lib_dir ${lib} SOURCE_DIR)
      set_source_files_properties(${lib_dir}/${item} TARGET_DIRECTORY ${lib}
                                  PROPERTIES COMPILE_OPTIONS -fsanitize=fuzzer-no-link)
    endif()
  endforeach()
  add_custom_target(iso_fuzzers)
endif()

foreach(name IN LISTS ISO_FUZZ_TARGETS)
  add_executable(iso_fuzz_replay_${name} fuzz_${name}.cpp replay_main.cpp)
  iso_fuzz_link(iso_fuzz_replay_${name} ${name})
  set(inputs ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
  if(IS_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
    list(APPEND inputs ${CMAKE_CURRENT_SOURCE_DIR}/regressions/${name})
  endif()
  add_test(NAME fuzz.replay.${name} COMMAND iso_fuzz_replay_${name} ${inputs})
  set_tests_properties(fuzz.replay.${name} PROPERTIES LABELS "unit" TIMEOUT 60)

  if(ISO_FUZZ)
    add_executable(fuzz_${name} fuzz_${name}.cpp)
    iso_fuzz_link(fuzz_${name} ${name})
    target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
    add_dependencies(iso_fuzzers fuzz_${name})
  endif()
endforeach()
