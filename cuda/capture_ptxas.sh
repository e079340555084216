#!/bin/sh
# The CUDA backend's compiler launcher (cuda/CMakeLists.txt): runs the compile command it is given ("$@", ccache
# first when it is installed) with ptxas' resource report (--resource-usage) going to the file $1 instead of the
# build log, and every other line of the compiler's error stream (warnings, errors) to the build log as before.
# The resource check (resource_budget.cmake) and tests/gpu/stage.sh read that file, so the kernels are compiled
# once for the library and the check instead of twice.
#   sh capture_ptxas.sh LOG COMPILER ARGS...
log=$1
shift
"$@" 2>"$log.part"
rc=$?
grep -v -E "^ptxas info|^ +[0-9]+ bytes stack frame" "$log.part" >&2
mv -f "$log.part" "$log"
exit $rc
