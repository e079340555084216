#pragma once
/// What the scheduler suites submit: a real tiny tree behind a ready future (as the registry hands out), and a
/// job whose id travels in its isovalue so that a fake backend can tell jobs apart.
#include <cstdint>
#include <future>

#include "iso/render_tree.h"
#include "iso/server/scheduler.h"
#include "iso/synthetic.h"

namespace iso::server::test {

inline TreeFuture tiny_tree() {
  static const TreePtr tree = [] {
    BuildOptions o;
    o.degree = 1;
    return RenderTree::build(make_sphere(16), o);
  }();
  std::promise<TreePtr> p;
  p.set_value(tree);
  return p.get_future().share();
}

inline RenderJob job(std::int64_t id, int w = 64, int h = 48, proto::Quality q = proto::Quality::still) {
  RenderJob j;
  j.request.id = id;
  j.request.dataset = "tiny";
  j.request.quality = q;
  j.request.frame.camera.eye = {40, 40, 40};
  j.request.frame.camera.target = {7.5, 7.5, 7.5};
  j.request.frame.camera.up = {0, 0, 1};
  j.request.frame.camera.width = w;
  j.request.frame.camera.height = h;
  j.request.frame.isos = {IsoSurface{double(id)}};
  j.tree = tiny_tree();
  return j;
}

}  // namespace iso::server::test
