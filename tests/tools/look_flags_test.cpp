// The looking-inside flags of `isowave render` (tools/isowave/look_flags.h): each form parsed to the plane
// convention, and every malformed value refused with an error naming its flag.
#include <gtest/gtest.h>

#include <string>

#include "isowave/look_flags.h"

using namespace iso;
using namespace iso::cli;

namespace {

/// The flag a CLI::ValidationError names, or "" when `f` threw none.
template <class F>
std::string refused_flag(F f) {
  try {
    f();
  } catch (const CLI::ValidationError& e) {
    return std::string(e.what()).substr(0, std::string(e.what()).find(':'));
  }
  return "";
}

FrameRequest applied(const LookArgs& a, int degree = 3) {
  FrameRequest r;
  a.apply(r, degree);
  return r;
}

}  // namespace

TEST(LookFlags, ClipFormsFollowThePlaneConvention) {
  const ClipPlane p = parse_clip("0,3,4,-2.5");
  EXPECT_EQ(p.normal, (std::array<double, 3>{0, 3, 4}));
  EXPECT_EQ(p.offset, -2.5);
  EXPECT_TRUE(p.cap);
  const ClipPlane x = parse_clip("x=10");  // keeps x ≤ 10
  EXPECT_EQ(x.normal, (std::array<double, 3>{1, 0, 0}));
  EXPECT_EQ(x.offset, 10);
  const ClipPlane my = parse_clip("-y=4:nocap");  // keeps y ≥ 4: −y ≤ −4
  EXPECT_EQ(my.normal, (std::array<double, 3>{0, -1, 0}));
  EXPECT_EQ(my.offset, -4);
  EXPECT_FALSE(my.cap);
  EXPECT_FALSE(parse_clip("1,1,0,3:nocap").cap);
  EXPECT_EQ(parse_clip("z=-1.5").normal, (std::array<double, 3>{0, 0, 1}));
}

TEST(LookFlags, BadClipCropAndRangeNameTheirFlag) {
  for (const char* bad : {"", "1,2,3", "1,2,3,4,5", "0,0,0,1", "1,a,0,2", "1,0,0,nan", "1,0,0,inf", "1,0,0,2,",
                          "w=3", "+x=3", "X=3", "x=", "x=abc", "x=3:cap", "x=3:", "1,0,0,2:nocapp"}) {
    SCOPED_TRACE(bad);
    EXPECT_EQ(refused_flag([&] { parse_clip(bad); }), "--clip");
  }
  for (const char* bad : {"0,0,0,1,1", "0,0,0,1,1,1,1", "0,0,0,1,x,1", "0,5,0,1,4,1", "0,0,0,1,1,1e999"}) {
    SCOPED_TRACE(bad);
    EXPECT_EQ(refused_flag([&] { parse_crop(bad, true); }), "--crop");
  }
  for (const char* bad : {"1", "1,2,3", "2,2", "3,2", "a,1", "0,inf"}) {
    SCOPED_TRACE(bad);
    EXPECT_EQ(refused_flag([&] { parse_color_range(bad); }), "--color-range");
  }
  LookArgs seven;
  seven.clip.assign(7, "x=1");
  EXPECT_EQ(refused_flag([&] { applied(seven); }), "--clip");
  LookArgs nocrop;
  nocrop.no_crop_cap = true;
  EXPECT_EQ(refused_flag([&] { applied(nocrop); }), "--no-crop-cap");
  LookArgs by;
  by.color_by = "normal";
  EXPECT_EQ(refused_flag([&] { applied(by); }), "--color-by");
  LookArgs map;
  map.colormap = "jet";
  EXPECT_EQ(refused_flag([&] { applied(map); }), "--colormap");
  LookArgs side;
  side.inside = "left";
  EXPECT_EQ(refused_flag([&] { applied(side); }), "--inside");
  LookArgs curv;
  curv.color_by = "mean_curvature";
  EXPECT_EQ(refused_flag([&] { applied(curv, 1); }), "--color-by");  // no curvature at degree 1
  EXPECT_EQ(refused_flag([&] { applied(curv, 2); }), "");
}

TEST(LookFlags, ApplyFillsTheRequest) {
  const FrameRequest none = applied(LookArgs{});
  EXPECT_TRUE(none.clip.empty());
  EXPECT_FALSE(none.crop.enabled);
  EXPECT_EQ(none.inside, Inside::above);
  EXPECT_EQ(none.color.by, ColorBy::fixed);
  EXPECT_TRUE(none.color.auto_range);

  LookArgs a;
  a.clip = {"x=3", "0,0,1,7:nocap"};
  a.crop = "0,1,2,10,11,12";
  a.no_crop_cap = true;
  a.inside = "below";
  a.color_by = "gaussian_curvature";
  a.color_range = "-0.5,0.5";
  const FrameRequest r = applied(a);
  ASSERT_EQ(r.clip.size(), 2u);
  EXPECT_EQ(r.clip[1].offset, 7);
  EXPECT_FALSE(r.clip[1].cap);
  EXPECT_TRUE(r.crop.enabled);
  EXPECT_FALSE(r.crop.cap);
  EXPECT_EQ(r.crop.lo, (std::array<double, 3>{0, 1, 2}));
  EXPECT_EQ(r.crop.hi, (std::array<double, 3>{10, 11, 12}));
  EXPECT_EQ(r.inside, Inside::below);
  EXPECT_EQ(r.color.by, ColorBy::gaussian_curvature);
  EXPECT_EQ(r.color.map, Colormap::coolwarm);  // curvature's default map
  EXPECT_FALSE(r.color.auto_range);
  EXPECT_EQ(r.color.lo, -0.5);
  EXPECT_EQ(r.color.hi, 0.5);

  LookArgs v;
  v.color_by = "value";
  v.colormap = "gray";
  v.crop = "1,1,1,1,1,1";  // a box of zero size is allowed (min = max)
  const FrameRequest rv = applied(v);
  EXPECT_EQ(rv.color.map, Colormap::grey);
  EXPECT_TRUE(rv.crop.cap);  // caps unless --no-crop-cap
}
