# The CUDA backend's tree residency (cuda/src/resident_trees.h: budget, LRU eviction, holds, waits for room) on
# a fake device: plain C++, so it builds and runs in every build, with or without CUDA.
add_executable(iso_cuda_residency_tests resident_trees_test.cpp)
target_link_libraries(iso_cuda_residency_tests PRIVATE iso::cuda_residency GTest::gtest GTest::gtest_main Threads::Threads)
iso_set_warnings(iso_cuda_residency_tests)
iso_enable_sanitizers(iso_cuda_residency_tests)
gtest_discover_tests(iso_cuda_residency_tests PROPERTIES LABELS "unit" TIMEOUT 60 DISCOVERY_TIMEOUT 60)
