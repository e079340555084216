# Sourced by the build scripts (deploy/build.sh, deploy/sanitize.sh, tests/gpu/stage.sh) before they configure.
# A new build tree gets Ninja when it is installed: make builds target by target, so the server's sources waited
# for the CUDA backend's long compile with one core idle; Ninja compiles any target's sources meanwhile. An
# existing tree keeps the generator it was made with (CMake ignores CMAKE_GENERATOR there).
if command -v ninja >/dev/null; then export CMAKE_GENERATOR="${CMAKE_GENERATOR:-Ninja}"; fi
