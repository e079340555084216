# Warnings for every isowave target; CUDA gets its own list (nvcc forwards host flags with -Xcompiler).
function(iso_set_warnings target)
  set(cxx_warnings -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor -Wcast-align -Wunused
                   -Woverloaded-virtual -Wnull-dereference -Wformat=2 -Wimplicit-fallthrough)
  set(cuda_warnings -Xcompiler=-Wall,-Wextra)
  target_compile_options(${target} PRIVATE
    $<$<COMPILE_LANGUAGE:CXX>:${cxx_warnings}>
    $<$<COMPILE_LANGUAGE:CUDA>:${cuda_warnings}>)
endfunction()
