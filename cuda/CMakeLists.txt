# iso::cuda — the CUDA backend. It includes renderer/ headers; renderer/ never includes cuda/. Detection happens in
# the top-level CMakeLists.txt (ISOWAVE_CUDA=AUTO|ON|OFF), so the build works without nvcc: then iso_cuda is the
# small no_cuda.cpp whose entry points say why there is no GPU backend, and the rest of the build is unchanged.
# Only the runtime API is used, linked statically (CUDA::cudart_static); never libcuda (-lcuda).

# The resident-tree logic (budget, LRU eviction, holds) is plain C++ behind TreeDevice (src/tree_device.h), so it
# builds in every build and is tested on a fake device without CUDA (tests/cuda); the backend hands it the
# runtime (src/cuda_tree_device.cpp).
add_library(iso_cuda_residency STATIC src/resident_trees.cpp)
add_library(iso::cuda_residency ALIAS iso_cuda_residency)
target_include_directories(iso_cuda_residency PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(iso_cuda_residency PUBLIC iso::renderer)
iso_set_warnings(iso_cuda_residency)
iso_enable_sanitizers(iso_cuda_residency)

if(NOT ISO_HAVE_CUDA)
  add_library(iso_cuda STATIC src/no_cuda.cpp)
  add_library(iso::cuda ALIAS iso_cuda)
  target_include_directories(iso_cuda PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
  target_link_libraries(iso_cuda PUBLIC iso::renderer)
  iso_set_warnings(iso_cuda)
  iso_enable_sanitizers(iso_cuda)
  return()
endif()

enable_language(CUDA)
find_package(CUDAToolkit REQUIRED)
# CMake 3.25 knows no CUDA20: the per-ray headers are C++17-clean.
set(CMAKE_CUDA_STANDARD 17)
set(CMAKE_CUDA_STANDARD_REQUIRED ON)
# Turing to Hopper (the H100 is sm_90). One architecture (-DISO_CUDA_ARCHITECTURES=90) builds ~5× faster.
set(ISO_CUDA_ARCHITECTURES "75;80;86;89;90" CACHE STRING "CUDA architectures of the isowave CUDA backend")

# -lineinfo maps device code to source lines for compute-sanitizer and ncu (tests/gpu/stage.sh turns it on).
option(ISO_CUDA_LINEINFO "Compile the CUDA kernels with -lineinfo" OFF)

# The backend library; `fmad_off` builds it with --fmad=false (no FMA contraction in device code, as g++ does not
# contract in ISO C++ mode), so a parity failure can be told apart from FMA rounding (iso_gpu_tests_nofma).
function(iso_add_cuda_backend name)
  cmake_parse_arguments(arg "FMAD_OFF;EXCLUDE_FROM_ALL" "" "" ${ARGN})
  set(exclude "")
  if(arg_EXCLUDE_FROM_ALL)
    set(exclude EXCLUDE_FROM_ALL)
  endif()
  add_library(${name} STATIC ${exclude} src/cuda_backend.cu src/cuda_tree_device.cpp)
  set_target_properties(${name} PROPERTIES CUDA_ARCHITECTURES "${ISO_CUDA_ARCHITECTURES}")
  target_include_directories(${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
  target_link_libraries(${name} PUBLIC iso::renderer PRIVATE iso::cuda_residency CUDA::cudart_static)
  # --threads=0: nvcc compiles the architectures in parallel, one per processor (five of them, about a minute each
  # after a minute of front end, were the longest serial step of a build). --resource-usage: ptxas' report, which
  # capture_ptxas.sh keeps out of the build log in ${name}.ptxas.txt for iso_cuda_resource_check.
  target_compile_options(${name} PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--expt-relaxed-constexpr --threads=0 --resource-usage>)
  set(launcher sh ${CMAKE_CURRENT_SOURCE_DIR}/capture_ptxas.sh ${CMAKE_CURRENT_BINARY_DIR}/${name}.ptxas.txt)
  if(ISO_CCACHE)
    list(APPEND launcher ${ISO_CCACHE})
  endif()
  set_target_properties(${name} PROPERTIES CUDA_COMPILER_LAUNCHER "${launcher}")
  if(ISO_CUDA_LINEINFO)
    target_compile_options(${name} PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:-lineinfo>)
  endif()
  if(arg_FMAD_OFF)
    target_compile_options(${name} PRIVATE $<$<COMPILE_LANGUAGE:CUDA>:--fmad=false>)
  endif()
  iso_set_warnings(${name})
endfunction()

iso_add_cuda_backend(iso_cuda)
add_library(iso::cuda ALIAS iso_cuda)
iso_add_cuda_backend(iso_cuda_nofma FMAD_OFF EXCLUDE_FROM_ALL)

# Registers, stack and spills of every kernel instantiation, from the ptxas report of iso_cuda's own compile for
# the newest architecture, checked against a budget (cuda/resource_budget.cmake): a change to the per-ray code
# that grows them fails the build, and the table is printed in the build log either way.
list(GET ISO_CUDA_ARCHITECTURES -1 iso_cuda_check_arch)
set(iso_stamp ${CMAKE_CURRENT_BINARY_DIR}/ptxas_budget_sm${iso_cuda_check_arch}.ok)
add_custom_command(
  OUTPUT ${iso_stamp}
  COMMAND ${CMAKE_COMMAND} -DLOG=${CMAKE_CURRENT_BINARY_DIR}/iso_cuda.ptxas.txt -DARCH=${iso_cuda_check_arch}
          -DSTAMP=${iso_stamp} -P ${CMAKE_CURRENT_SOURCE_DIR}/resource_budget.cmake
  # iso_cuda: re-run whenever the backend is recompiled (which rewrites its report).
  DEPENDS iso_cuda resource_budget.cmake
  COMMENT "ptxas resource usage of the CUDA kernels (sm_${iso_cuda_check_arch}) against the budget"
  VERBATIM)
add_custom_target(iso_cuda_resource_check ALL DEPENDS ${iso_stamp})
