// Frame::use_memory: a backend may move a frame's buffers to memory of its own (the CUDA backend: pinned host
// memory, so that its readback lands in the frame with no host copy). The buffers must then come from that
// memory, stay there across frames and size changes, and hold the same pixels as a frame on the heap.
#include <gtest/gtest.h>

#include <cstddef>
#include <memory_resource>

#include "iso/cpu_renderer.h"
#include "iso/synthetic.h"
#include "support/test_support.h"

namespace iso {
namespace {

/// The heap, counting what it hands out.
class CountingMemory final : public std::pmr::memory_resource {
 public:
  std::size_t live_bytes = 0, allocations = 0;

 private:
  void* do_allocate(std::size_t bytes, std::size_t alignment) override {
    live_bytes += bytes;
    ++allocations;
    return std::pmr::new_delete_resource()->allocate(bytes, alignment);
  }
  void do_deallocate(void* p, std::size_t bytes, std::size_t alignment) override {
    live_bytes -= bytes;
    std::pmr::new_delete_resource()->deallocate(p, bytes, alignment);
  }
  bool do_is_equal(const std::pmr::memory_resource& o) const noexcept override { return this == &o; }
};

TEST(FrameMemory, BuffersComeFromTheFramesMemoryAndHoldTheSamePixels) {
  CountingMemory memory;
  {
    auto tree = test::build_tree(make_sphere(32), 2, 1);
    CpuRenderer cpu(tree);
    Frame heap, own;
    cpu.render(test::sphere32_view(40, 30), heap);  // sized on the heap first: use_memory must move it
    own = heap;
    own.use_memory(&memory);
    EXPECT_EQ(own.memory(), &memory);
    EXPECT_TRUE(own.rgb.empty() && own.depth.empty() && own.normals.empty()) << "use_memory empties the buffers";
    for (auto [w, h] : {std::pair{40, 30}, std::pair{40, 30}, std::pair{57, 23}}) {
      const FrameRequest r = test::sphere32_view(w, h);
      cpu.render(r, heap);
      cpu.render(r, own);
      EXPECT_EQ(own.memory(), &memory) << "rendering keeps the frame's memory";
      EXPECT_EQ(own.depth.get_allocator().resource(), &memory);
      EXPECT_EQ(own.normals.get_allocator().resource(), &memory);
      const std::size_t pixels = static_cast<std::size_t>(w) * h;
      EXPECT_GE(memory.live_bytes, pixels * (3 + 4 + 12)) << "rgb, depth and normals live in the frame's memory";
      EXPECT_EQ(own.rgb, heap.rgb);
      EXPECT_EQ(own.depth, heap.depth);
      EXPECT_EQ(own.normals, heap.normals);
    }
    const std::size_t allocations = memory.allocations;
    own.use_memory(&memory);  // the same memory again: nothing is dropped
    EXPECT_EQ(memory.allocations, allocations);
    EXPECT_FALSE(own.rgb.empty());
    own.use_memory(std::pmr::new_delete_resource());  // and back to the heap: everything returned
    EXPECT_EQ(memory.live_bytes, 0u);
  }
  EXPECT_EQ(memory.live_bytes, 0u);
}

}  // namespace
}  // namespace iso
