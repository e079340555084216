# Optional sanitizers for debugging: cmake -DISO_SANITIZE=address,undefined
set(ISO_SANITIZE "" CACHE STRING "Comma-separated sanitizers (address, undefined, thread)")
function(iso_enable_sanitizers target)
  if(ISO_SANITIZE)
    target_compile_options(${target} PRIVATE -fsanitize=${ISO_SANITIZE} -fno-omit-frame-pointer)
    target_link_options(${target} PRIVATE -fsanitize=${ISO_SANITIZE})
  endif()
endfunction()
