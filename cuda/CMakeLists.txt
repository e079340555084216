# iso::cuda — the CUDA backend (a later stage). It will include renderer/ headers; renderer/ never includes cuda/.
# Nothing is built here yet; detection happens in the top-level CMakeLists.txt so that the build works without nvcc.
if(ISO_HAVE_CUDA)
  message(STATUS "isowave: CUDA backend sources not present yet (planned stage)")
endif()
