#pragma once
/// \file pixel_kernel_setup.h
/// Host side of the pixel body: a FrameRequest and its tree become the PixelKernel every backend runs
/// (pixel_kernel.h). The output pointers are the caller's: host buffers on the CPU, device buffers on a GPU.

#include "iso/frame.h"
#include "iso/pixel_kernel.h"
#include "iso/render_tree.h"

namespace iso {

static_assert(PixelKernel<float>::kAutoLevelValue == kAutoLevel, "pixel_kernel.h and frame.h disagree on auto-LOD");

/// Auto-LOD's inputs for `request` on `tree`.
LodParams make_lod_params(const RenderTree& tree, const FrameRequest& request);

/// The clip planes, crop box, caps and colouring of `request` (validated) in `params`: shared by the frames'
/// kernels and the pick's ray, so a pick sees what the frame shows.
template <class T>
void set_look_inside(TraceParams<T>& params, const RenderTree& tree, const FrameRequest& request);
extern template void set_look_inside<float>(TraceParams<float>&, const RenderTree&, const FrameRequest&);
extern template void set_look_inside<double>(TraceParams<double>&, const RenderTree&, const FrameRequest&);

/// The sampling view of a level-0 LevelView (h = 1), for FrameRequest::second_tree: host pointers from a host
/// view, device pointers from a device copy's view.
SampleView sample_view(const LevelView& view);

/// The per-frame constants of `request` (already validated) on `tree`, with null output pointers.
template <class T>
PixelKernel<T> make_pixel_kernel(const RenderTree& tree, const FrameRequest& request);

extern template PixelKernel<float> make_pixel_kernel<float>(const RenderTree&, const FrameRequest&);
extern template PixelKernel<double> make_pixel_kernel<double>(const RenderTree&, const FrameRequest&);

}  // namespace iso
