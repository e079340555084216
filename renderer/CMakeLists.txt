# iso::renderer — the core library: volumes, spline field, wavelets, render tree and the CPU ray caster.
# Plain C++20 with zlib only; no Boost, JSON, JPEG or CUDA headers (see ../shared/DESIGN.md).
file(GLOB ISO_RENDERER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(iso_renderer STATIC ${ISO_RENDERER_SOURCES})
add_library(iso::renderer ALIAS iso_renderer)
target_include_directories(iso_renderer PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(iso_renderer PUBLIC Threads::Threads PRIVATE ZLIB::ZLIB)
if(ISO_HAVE_GDCM)
  # Private: GDCM's headers stay inside volume_dicom.cpp, so nothing that includes the renderer sees them.
  target_include_directories(iso_renderer SYSTEM PRIVATE ${GDCM_INCLUDE_DIRS})
  target_link_libraries(iso_renderer PRIVATE gdcmMSFF PkgConfig::ISO_MINIZIP)
  target_compile_definitions(iso_renderer PRIVATE ISO_HAVE_GDCM)
endif()
# Host-compiler flags only: nvcc rejects each of them, and CUDA targets link this library too. The CUDA
# backend sets its own device flags.
if(ISOWAVE_NATIVE)
  target_compile_options(iso_renderer PUBLIC $<$<COMPILE_LANGUAGE:CXX>:-march=native>)
else()
  # Without AVX, GCC notes that the per-ray code's 32-byte lane vectors would be passed differently in an AVX
  # build (-Wpsabi). Those functions are inline, built with one set of flags per binary: no call crosses the two.
  target_compile_options(iso_renderer PUBLIC $<$<COMPILE_LANGUAGE:CXX>:-Wno-psabi>)
endif()
# The per-ray code must stay deterministic: no -ffast-math, but allow contraction into FMAs, and let sqrt
# and friends compile inline (no errno, no trap semantics; results are the same IEEE values).
target_compile_options(iso_renderer PUBLIC
  $<$<COMPILE_LANGUAGE:CXX>:-ffp-contract=fast -fno-math-errno -fno-trapping-math>)
iso_set_warnings(iso_renderer)
iso_enable_sanitizers(iso_renderer)
