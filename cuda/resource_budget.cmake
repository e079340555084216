# Reads ptxas' resource report of the CUDA backend's compile (iso_cuda.ptxas.txt, which capture_ptxas.sh writes
# while iso_cuda compiles), prints registers, stack and spills per kernel instantiation for one architecture, and
# fails when one is over its budget (then no stamp is written, so the next build checks again). Run by the
# iso_cuda_resource_check target:
#   cmake -DLOG=…/iso_cuda.ptxas.txt -DARCH=90 -DSTAMP=file -P resource_budget.cmake
#
# Budgets per instantiation (render_band<T, D>), bytes of stack frame and of spill stores, with nvcc 13.0 for
# sm_90 (registers / stack / spill stores):
#   when the backend was written: float  d1 97 / 4176 / 0,  d2 127 / 4176 / 0,  d3 254 / 4176 / 0
#                                 double d1 158 / 8040 / 0, d2 228 / 8040 / 0,  d3 255 / 8704 / 712
#   after the traversal stack was cut to its bound (3·(kMaxMips − 1) + 1 entries, children reversed in place) and
#   the root finder's nodes lost their upper bound (dyadic, so lo + 2^-depth exactly):
#                                 float  d1 96 / 3096 / 0,  d2 128 / 3096 / 0,  d3 255 / 3096 / 0
#                                 double d1 156 / 6184 / 0, d2 226 / 6184 / 0,  d3 255 / 6824 / 732
#   with the per-cell range test before the gather (issue 11; the CPU-only nearest-child shortcut in traverse.h
#   is compiled out on the device, since with it double d3 spilled 1024 B):
#                                 float  d1 96 / 3096 / 0,  d2 128 / 3096 / 0,  d3 255 / 3096 / 0
#                                 double d1 156 / 6184 / 0, d2 222 / 6184 / 0,  d3 255 / 6808 / 708
#   with clip planes, caps and colouring (issue 21): the kernel's parameters grew by ClipParams + ColorParams
#   (float 164 B, double 312 B), which ptxas keeps on the stack with the rest of PixelKernel (the visitors hold
#   references into it), and a hit's colouring is out of line (ISO_HD_COLD, hd.h): inlined, its registers made
#   double d3 spill 1816 B; out of line d3 spills 112 B (the colouring itself 72 B, not counted here) and float
#   d3 uses 233 registers instead of 254:
#                                 float  d1 118 / 3328 / 0, d2 160 / 3408 / 0,  d3 233 / 3552 / 0
#                                 double d1 186 / 6632 / 0, d2 224 / 6784 / 0,  d3 255 / 7256 / 112
#   with the second dataset sampled at hits (issue 21; its SampleView adds 64 B of parameters; its sampling is out
#   of line, inlined into the cap path it raised float d1 to 144 registers):
#                                 float  d1 138 / 3408 / 0, d2 176 / 3480 / 0,  d3 232 / 3632 / 0
#                                 double d1 250 / 6696 / 0, d2 246 / 6848 / 0,  d3 255 / 7320 / 112
# The budgets add ~3% (and 64 B of spills) so that a compiler update's noise does not fail a build. Lower them when
# the per-ray code gets leaner; raise them only with a measurement that says why.
set(budget_regs 255)
set(budget_stack_float_1 3504)
set(budget_stack_float_2 3584)
set(budget_stack_float_3 3744)
set(budget_stack_double_1 6896)
set(budget_stack_double_2 7056)
set(budget_stack_double_3 7544)
set(budget_spill_float_1 64)
set(budget_spill_float_2 64)
set(budget_spill_float_3 64)
set(budget_spill_double_1 64)
set(budget_spill_double_2 64)
set(budget_spill_double_3 192)
# The error-bounded auto level's kernels (render_band_lod<T, D>, issue 22: trace_ray_lod, a second cell visitor
# and the per-level loop), measured with nvcc 13.0 for sm_90 when written (registers / stack / spill stores):
#   float d1 ? / 3600 / 0, d2 ? / 3696 / 0, d3 ? / 3824 / 0; double d1 ? / 7000 / 8, d2 ? / 7216 / 112,
#   d3 255 / 8448 / 1088. Budgets ~3% above. Their stack sets the device's per-thread stack reserve (the largest
#   kernel's): 8.4 KB instead of 7.4 KB for double frames.
set(budget_stack_lod_float_1 3712)
set(budget_stack_lod_float_2 3808)
set(budget_stack_lod_float_3 3936)
set(budget_stack_lod_double_1 7216)
set(budget_stack_lod_double_2 7440)
set(budget_stack_lod_double_3 8704)
set(budget_spill_lod_float_1 64)
set(budget_spill_lod_float_2 64)
set(budget_spill_lod_float_3 64)
set(budget_spill_lod_double_1 64)
set(budget_spill_lod_double_2 192)
set(budget_spill_lod_double_3 1152)

file(REMOVE ${STAMP})
if(NOT EXISTS "${LOG}")
  message(FATAL_ERROR "no ptxas report at ${LOG}: it is written while iso_cuda compiles (cuda/capture_ptxas.sh); "
                      "delete iso_cuda's object files and build again")
endif()
file(READ "${LOG}" log)

# ptxas prints, per entry function and architecture: "Compiling entry function '<mangled>' for 'sm_NN'", then "N
# bytes stack frame, S bytes spill stores, L bytes spill loads", then "Used R registers". nvcc --threads prints
# each architecture's report whole. Only ARCH's entries count.
string(REPLACE "\n" ";" lines "${log}")
set(kernel "")
set(failures "")
set(seen 0)
foreach(line IN LISTS lines)
  if(line MATCHES "Compiling entry function '([^']+)' for 'sm_([0-9a-z]+)'")
    set(kernel "")
    set(entry_arch ${CMAKE_MATCH_2})
    if(entry_arch STREQUAL ARCH AND CMAKE_MATCH_1 MATCHES "render_band(_lod)?I([fd])Li([123])E")
      set(type float)
      if(CMAKE_MATCH_2 STREQUAL "d")
        set(type double)
      endif()
      set(kernel "${type}_${CMAKE_MATCH_3}")
      if(CMAKE_MATCH_1)
        set(kernel "lod_${kernel}")
      endif()
    endif()
  elseif(kernel AND line MATCHES "([0-9]+) bytes stack frame, ([0-9]+) bytes spill stores, ([0-9]+) bytes spill loads")
    set(stack_${kernel} ${CMAKE_MATCH_1})
    set(spill_${kernel} ${CMAKE_MATCH_2})
  elseif(kernel AND line MATCHES "Used ([0-9]+) registers")
    set(regs ${CMAKE_MATCH_1})
    math(EXPR seen "${seen} + 1")
    message(STATUS "render_band<${kernel}> sm_${ARCH}: ${regs} registers, ${stack_${kernel}} B stack, "
                   "${spill_${kernel}} B spill stores (budget ${budget_regs} / ${budget_stack_${kernel}} / "
                   "${budget_spill_${kernel}})")
    if(regs GREATER budget_regs OR stack_${kernel} GREATER budget_stack_${kernel}
       OR spill_${kernel} GREATER budget_spill_${kernel})
      list(APPEND failures "render_band<${kernel}>")
    endif()
    set(kernel "")
  endif()
endforeach()
if(NOT seen EQUAL 12)
  message(FATAL_ERROR "expected ptxas figures for 12 render_band and render_band_lod instantiations, found ${seen}; the report is "
                      "${LOG}")
endif()
if(failures)
  message(FATAL_ERROR "over the ptxas resource budget (cuda/resource_budget.cmake): ${failures}")
endif()
file(WRITE ${STAMP} "ok\n")
