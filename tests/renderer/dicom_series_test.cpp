// The DICOM series rules on made-up headers (no files, no GDCM): ordering by position along the normal, the
// spacing checks and their messages, what is left out, what is refused, the series choice, pixel decoding.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>

#include "iso/dicom.h"
#include "iso/dicom_series.h"
#include "support/test_support.h"

namespace {

using iso::dicom_detail::ImageHeader;
using iso::dicom_detail::SeriesGroup;
using ::testing::HasSubstr;

/// An axial CT slice at height z (mm) of a 4×3 image, 0.7 mm columns and 0.9 mm rows apart.
ImageHeader slice(double z, const std::string& file = "") {
  ImageHeader h;
  h.file = file.empty() ? "z" + std::to_string(z) + ".dcm" : file;
  h.series_uid = "1.2.3";
  h.series_number = 4;
  h.modality = "CT";
  h.rows = 3;
  h.columns = 4;
  h.bits_allocated = 16;
  h.bits_stored = 16;
  h.high_bit = 15;
  h.pixel_representation = 1;
  h.has_position = h.has_orientation = h.has_pixel_spacing = true;
  h.position = {-10, -20, z};
  h.orientation = {1, 0, 0, 0, 1, 0};
  h.pixel_spacing = {0.9, 0.7};
  return h;
}

SeriesGroup series_at(const std::vector<double>& zs) {
  SeriesGroup g;
  g.uid = "1.2.3";
  for (double z : zs) g.images.push_back(slice(z));
  return g;
}

std::string plan_error(const SeriesGroup& g) {
  try {
    iso::dicom_detail::plan_series(g, "folder");
  } catch (const iso::VolumeError& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(DicomSeries, OrdersByPositionAlongTheNormalNotByFileOrder) {
  SeriesGroup g = series_at({5, 2, 3.5, 0.5, 8, 6.5});
  const auto plan = iso::dicom_detail::plan_series(g, "folder");
  ASSERT_EQ(plan.slices.size(), 6u);
  for (std::size_t k = 0; k < 6; ++k) EXPECT_DOUBLE_EQ(plan.slices[k].position[2], 0.5 + 1.5 * double(k));
  EXPECT_EQ(plan.dims, (std::array<int, 3>{4, 3, 6}));
  // x follows the columns (PixelSpacing[1]), y the rows (PixelSpacing[0]), z the positions.
  EXPECT_DOUBLE_EQ(plan.spacing[0], 0.7);
  EXPECT_DOUBLE_EQ(plan.spacing[1], 0.9);
  EXPECT_DOUBLE_EQ(plan.spacing[2], 1.5);
  EXPECT_EQ(plan.orientation.origin, (std::array<double, 3>{-10, -20, 0.5}));
  EXPECT_EQ(plan.orientation.axes[2], (std::array<double, 3>{0, 0, 1}));
}

TEST(DicomSeries, SlicesOrderedAlongAFlippedOrObliqueNormal) {
  // Row along -x and column along +y: the normal is -z, so the highest slice comes first.
  SeriesGroup flipped = series_at({0, 1, 2});
  for (auto& h : flipped.images) h.orientation = {-1, 0, 0, 0, 1, 0};
  const auto p = iso::dicom_detail::plan_series(flipped, "folder");
  EXPECT_DOUBLE_EQ(p.slices.front().position[2], 2);
  EXPECT_EQ(p.orientation.axes[2], (std::array<double, 3>{0, 0, -1}));
  // Oblique but orthonormal: rotated 30° about x, positions stepped along the rotated normal.
  const double c = std::cos(M_PI / 6), s = std::sin(M_PI / 6);
  SeriesGroup oblique;
  for (int k : {2, 0, 1, 3}) {
    ImageHeader h = slice(0);
    h.orientation = {1, 0, 0, 0, c, s};
    h.position = {0, -2.0 * k * s, 2.0 * k * c};  // n = row × col = (0, -s, c)
    oblique.images.push_back(h);
  }
  const auto q = iso::dicom_detail::plan_series(oblique, "folder");
  EXPECT_NEAR(q.spacing[2], 2.0, 1e-12);
  EXPECT_NEAR(q.orientation.axes[2][1], -s, 1e-12);
  EXPECT_NEAR(q.slices.back().position[2], 6 * c, 1e-12);
}

TEST(DicomSeries, AMissingSliceIsNamedWithItsGap) {
  const std::string e = plan_error(series_at({0, 1.5, 3, 6, 7.5}));
  EXPECT_THAT(e, HasSubstr("1 slice(s) missing between z3.000000.dcm (at 3 mm) and z6.000000.dcm (at 6 mm)"));
  EXPECT_THAT(e, HasSubstr("a gap of 3 mm where the spacing is 1.5 mm"));
}

TEST(DicomSeries, VaryingSpacingIsRefusedButOnePercentPasses) {
  EXPECT_THAT(plan_error(series_at({0, 1.5, 3, 4.2, 5.7})), HasSubstr("slice spacing varies: 1.2 mm between"));
  EXPECT_EQ(plan_error(series_at({0, 1.5, 3.01, 4.5, 6.0})), "(no error)");  // 0.7% off
}

TEST(DicomSeries, LocalizersAndOtherGeometriesAreLeftOutAndCounted) {
  SeriesGroup g = series_at({0, 1, 2, 3});
  ImageHeader scout = slice(1.5, "scout.dcm");
  scout.image_type = "ORIGINAL\\PRIMARY\\LOCALIZER";
  scout.orientation = {0, 1, 0, 0, 0, -1};
  g.images.push_back(scout);
  ImageHeader small = slice(2.5, "small.dcm");
  small.rows = 2;
  g.images.push_back(small);
  const auto plan = iso::dicom_detail::plan_series(g, "folder");
  EXPECT_EQ(plan.slices.size(), 4u);
  EXPECT_EQ(plan.left_out, 2);
  ASSERT_EQ(plan.warnings.size(), 2u);
  EXPECT_THAT(plan.warnings[0], HasSubstr("1 localizer"));
  EXPECT_THAT(plan.warnings[1], HasSubstr("1 image(s) of another size or orientation"));
}

TEST(DicomSeries, TiltSkewDuplicatesAndColourAreRefused) {
  SeriesGroup tilted = series_at({0, 1, 2, 3});
  for (std::size_t k = 0; k < 4; ++k) tilted.images[k].position[1] += 0.2 * double(k);  // 11.3° of shear
  EXPECT_THAT(plan_error(tilted), HasSubstr("drift 0.6 mm sideways over 3 mm (a gantry tilt of 11.31°)"));
  // The attribute alone is refused too: the geometry then contradicts the acquisition.
  SeriesGroup tagged = series_at({0, 1, 2, 3});
  tagged.images[2].gantry_tilt = -12;
  EXPECT_THAT(plan_error(tagged), HasSubstr("z2.000000.dcm: GantryDetectorTilt is -12.00°: tilted acquisitions are refused"));

  // Two stacks interleaved side by side: first and last slice line up, the ones between do not.
  SeriesGroup zigzag = series_at({0, 1, 2, 3, 4});
  for (std::size_t k : {1u, 3u}) zigzag.images[k].position[0] += 2.0;
  EXPECT_THAT(plan_error(zigzag), HasSubstr("sideways"));

  SeriesGroup skewed = series_at({0, 1, 2});
  for (auto& h : skewed.images) h.orientation = {1, 0, 0, 0.1, 0.995, 0};
  EXPECT_THAT(plan_error(skewed), HasSubstr("not orthogonal"));

  EXPECT_THAT(plan_error(series_at({0, 1, 1, 2})), HasSubstr("at the same position as"));

  SeriesGroup rgb = series_at({0, 1});
  for (auto& h : rgb.images) h.samples_per_pixel = 3, h.photometric = "RGB";
  EXPECT_THAT(plan_error(rgb), HasSubstr("colour images (SamplesPerPixel 3, RGB)"));

  SeriesGroup lone = series_at({0});
  EXPECT_THAT(plan_error(lone), HasSubstr("1 usable slice: a volume needs at least 2"));
}

TEST(DicomSeries, MultiFrameImagesBecomeSlices) {
  SeriesGroup g;
  ImageHeader h = slice(10, "multi.dcm");
  h.frames = 5;
  h.slice_spacing = 2.5;
  g.images.push_back(h);
  auto plan = iso::dicom_detail::plan_series(g, "multi.dcm");
  ASSERT_EQ(plan.slices.size(), 5u);
  EXPECT_EQ(plan.slices[3].frame, 3);
  EXPECT_DOUBLE_EQ(plan.slices[3].position[2], 17.5);
  EXPECT_DOUBLE_EQ(plan.spacing[2], 2.5);
  // Per-frame positions win over the spacing, and are checked like slices.
  g.images[0].frame_positions = {{0, 0, 0}, {0, 0, 1}, {0, 0, 2}, {0, 0, 3.5}, {0, 0, 4.5}};
  EXPECT_THAT(plan_error(g), HasSubstr("slice spacing varies: 1.5 mm between multi.dcm frame 3 and multi.dcm frame 4"));
  g.images[0].frame_positions.clear();
  g.images[0].frames = 1 << 24;  // a small file may claim this many: refused before a header per frame is made
  EXPECT_THAT(plan_error(g), HasSubstr("16777216 frames: more than 65536 slices"));
  g.images[0].frames = 60000;
  g.images[0].rows = g.images[0].columns = 200;
  EXPECT_THAT(plan_error(g), HasSubstr("60000 frames of 200x200 exceed the limit of 2^31 voxels"));
  g.images[0].rows = 3;
  g.images[0].columns = 4;
  g.images[0].frames = 5;
  g.images[0].slice_spacing = 0;
  EXPECT_THAT(plan_error(g), HasSubstr("its slice spacing is unknown"));
}

TEST(DicomSeries, GroupsSortBySeriesNumberAndChoiceNamesTheOptions) {
  std::vector<ImageHeader> images;
  for (int n : {7, 2, 7, 2, 2}) {
    ImageHeader h = slice(double(images.size()));
    h.series_number = n;
    h.series_uid = n == 7 ? "9.9" : "1.1";
    images.push_back(h);
  }
  const auto groups = iso::dicom_detail::group_series(images);
  ASSERT_EQ(groups.size(), 2u);
  EXPECT_EQ(groups[0].uid, "1.1");
  EXPECT_EQ(groups[0].images.size(), 3u);
  EXPECT_EQ(&iso::dicom_detail::choose_series(groups, std::string("2"), "d"), &groups[1]);
  EXPECT_EQ(&iso::dicom_detail::choose_series(groups, std::string("9.9"), "d"), &groups[1]);
  auto error = [&](std::optional<std::string> s) {
    try {
      iso::dicom_detail::choose_series(groups, s, "d");
    } catch (const iso::VolumeError& e) {
      return std::string(e.what());
    }
    return std::string("(no error)");
  };
  EXPECT_THAT(error(std::nullopt), HasSubstr("holds 2 series; choose one with --series N"));
  EXPECT_THAT(error(std::nullopt), HasSubstr("1: series 2 CT, 3 image(s); 2: series 7 CT, 2 image(s)"));
  EXPECT_THAT(error(std::string("3")), HasSubstr("series 3 does not exist"));
  EXPECT_THAT(error(std::string("0")), HasSubstr("series 0 does not exist"));
  EXPECT_THAT(error(std::string("1.2")), HasSubstr("no series has the SeriesInstanceUID '1.2'"));
}

TEST(DicomSeries, DecodesStoredBitsSignAndRescale) {
  ImageHeader h = slice(0);
  h.rows = 1;
  h.columns = 4;
  h.slope = 2;
  h.intercept = -1024;
  // 12 of 16 bits stored, signed: 0x0FFF is -1, 0x0800 is -2048; the top 4 bits are overlay garbage.
  h.bits_stored = 12;
  h.high_bit = 11;
  const std::uint16_t raw[4] = {0xF005, 0x0FFF, 0x0800, 0x07FF};
  float out[4];
  iso::dicom_detail::decode_frame(h, reinterpret_cast<const unsigned char*>(raw), sizeof raw, out);
  EXPECT_FLOAT_EQ(out[0], 5 * 2 - 1024);
  EXPECT_FLOAT_EQ(out[1], -1 * 2 - 1024);
  EXPECT_FLOAT_EQ(out[2], -2048 * 2 - 1024);
  EXPECT_FLOAT_EQ(out[3], 2047 * 2 - 1024);
  h.pixel_representation = 0;  // unsigned: the same bits are 4095 and 2048
  iso::dicom_detail::decode_frame(h, reinterpret_cast<const unsigned char*>(raw), sizeof raw, out);
  EXPECT_FLOAT_EQ(out[1], 4095 * 2 - 1024);
  EXPECT_FLOAT_EQ(out[2], 2048 * 2 - 1024);
  EXPECT_THROW(iso::dicom_detail::decode_frame(h, reinterpret_cast<const unsigned char*>(raw), 7, out), iso::VolumeError);
}

TEST(DicomSeries, ParsesDecimalStringsAsDicomPadsThem) {
  double v[3] = {};
  EXPECT_EQ(iso::dicom_detail::parse_decimals(" -1.5\\2e1 \\3 ", v, 3), 3);
  EXPECT_DOUBLE_EQ(v[0], -1.5);
  EXPECT_DOUBLE_EQ(v[1], 20);
  EXPECT_EQ(iso::dicom_detail::parse_decimals(std::string("4\\x\\5", 5), v, 3), 1);
  EXPECT_EQ(iso::dicom_detail::parse_decimals(std::string("7\0", 2), v, 3), 1);
  EXPECT_EQ(iso::dicom_detail::parse_decimals("nan\\1", v, 2), 0);
}

// ---- a real series: the CPTAC-SAR MR scout of ../shared/data (3 axial slices, zipped; SOURCES.md) ----

TEST(DataDicom, RealMrScoutZipLoadsAsThreeAxialSlices) {
  ISO_REQUIRE_SHARED();
  const std::string path = iso::test::shared_path("data/dicom/cptac-sar_mr_scout_3slices.zip");
  if (!iso::dicom_supported()) GTEST_SKIP() << "this build reads no DICOM";
  const auto series = iso::list_dicom_series(path);
  ASSERT_EQ(series.size(), 1u);
  EXPECT_EQ(series[0].modality, "MR");
  EXPECT_EQ(series[0].usable, 3);
  EXPECT_EQ(series[0].problem, "");
  for (const iso::Volume& v : {iso::load_dicom(path), iso::load_dicom_isolated(path, {})}) {
    EXPECT_EQ(v.dims, (std::array<int, 3>{512, 512, 3}));
    EXPECT_NEAR(v.spacing[0], 0.976562, 1e-6);
    EXPECT_NEAR(v.spacing[2], 12.0, 1e-6);
    ASSERT_TRUE(v.orientation.has_value());
    EXPECT_EQ(v.orientation->axes[2], (std::array<double, 3>{0, 0, 1}));
    EXPECT_EQ(v.modality, "MR");
    EXPECT_EQ(v.unit, "");
    const auto range = v.value_range();
    EXPECT_EQ(range[0], 0.0f);
    EXPECT_EQ(range[1], 346.0f);
  }
}

// ---- element lengths, checked before GDCM sees a file ----

/// Explicit VR little endian elements, written by hand so that lengths can lie.
struct DicomBytes {
  std::vector<unsigned char> b = std::vector<unsigned char>(128, 0);
  DicomBytes() { text("DICM"); }
  void text(const std::string& t) { b.insert(b.end(), t.begin(), t.end()); }
  void u16(unsigned v) { b.push_back(static_cast<unsigned char>(v)), b.push_back(static_cast<unsigned char>(v >> 8)); }
  void u32(std::uint32_t v) { u16(v & 0xFFFF), u16(v >> 16); }
  void tag(unsigned g, unsigned e) { u16(g), u16(e); }
  void element(unsigned g, unsigned e, const char* vr, const std::string& value, std::uint32_t claimed = 0) {
    tag(g, e);
    text(vr);
    const bool long_vr = std::string("OBOWSQUNUT").find(vr) != std::string::npos;
    const std::uint32_t length = claimed ? claimed : static_cast<std::uint32_t>(value.size());
    if (long_vr) u16(0), u32(length);
    else u16(length);
    text(value);
  }
  std::string check() const {
    try {
      iso::dicom_detail::check_element_lengths(b.data(), b.size(), b.size(), "f.dcm");
    } catch (const iso::dicom_detail::TruncatedPixelData& e) {
      return std::string("pixel data: ") + e.what();
    } catch (const iso::VolumeError& e) {
      return e.what();
    }
    return "(no error)";
  }
};

DicomBytes with_meta() {
  DicomBytes d;
  d.element(0x0002, 0x0010, "UI", std::string("1.2.840.10008.1.2.1\0", 20));
  d.element(0x0008, 0x0060, "CS", "CT");
  return d;
}

TEST(DicomLengths, AWholeFileWithSequencesAndFragmentsPasses) {
  DicomBytes d = with_meta();
  // A defined-length sequence with one defined-length item holding one element.
  DicomBytes inner;
  inner.b.clear();
  inner.element(0x0018, 0x0088, "DS", "1.5 ");
  d.element(0x5200, 0x9229, "SQ", "", static_cast<std::uint32_t>(8 + inner.b.size()));
  d.tag(0xFFFE, 0xE000), d.u32(static_cast<std::uint32_t>(inner.b.size()));
  d.b.insert(d.b.end(), inner.b.begin(), inner.b.end());
  // Encapsulated pixel data: undefined length, an offset table and one fragment of bytes that look like a tag
  // with a huge length (they must be skipped, not walked), then the delimiter.
  d.tag(0x7FE0, 0x0010), d.text("OB"), d.u16(0), d.u32(0xFFFFFFFF);
  d.tag(0xFFFE, 0xE000), d.u32(0);
  d.tag(0xFFFE, 0xE000), d.u32(12);
  d.tag(0x0008, 0x0010), d.text("OB"), d.u16(0), d.u32(0x7FFFFFFF);
  d.tag(0xFFFE, 0xE0DD), d.u32(0);
  EXPECT_EQ(d.check(), "(no error)");
}

TEST(DicomLengths, ALyingLengthIsRefusedWhereverItIs) {
  DicomBytes top = with_meta();
  top.element(0x0008, 0x103E, "LO", "desc", 0xFFF0);
  EXPECT_THAT(top.check(), HasSubstr("f.dcm: truncated or damaged: element (0008,103E) at byte"));

  // Inside a sequence item (what made GDCM allocate 1.7 GB for a 2 KB file).
  DicomBytes nested = with_meta();
  nested.element(0x5200, 0x9230, "SQ", "", 0xFFFFFFFF);
  nested.tag(0xFFFE, 0xE000), nested.u32(0xFFFFFFFF);
  nested.element(0x0020, 0x0032, "OB", "", 0x6A000000);
  EXPECT_THAT(nested.check(), HasSubstr("element (0020,0032)"));

  DicomBytes item = with_meta();
  item.element(0x5200, 0x9230, "SQ", "", 0xFFFFFFFF);
  item.tag(0xFFFE, 0xE000), item.u32(0x40000000);
  EXPECT_THAT(item.check(), HasSubstr("an item at byte"));

  DicomBytes unordered = with_meta();
  unordered.element(0x002A, 0x0002, "US", "ab");
  unordered.element(0x0028, 0x0004, "CS", "MONOCHROME2 ");
  EXPECT_THAT(unordered.check(), HasSubstr("element (0028,0004) out of ascending tag order"));

  // An undefined-length UN: implicit-VR elements inside, which GDCM reads on. Refused, not left unwalked.
  DicomBytes un = with_meta();
  un.element(0x0009, 0x1001, "UN", "", 0xFFFFFFFF);
  un.tag(0xFFFE, 0xE000), un.u32(0xFFFFFFFF);
  un.tag(0x0009, 0x1002), un.u32(0xFFFFFFF0);
  EXPECT_THAT(un.check(), HasSubstr("a sequence stored as UN (0009,1001) is not read"));

  // An item longer than the defined-length sequence holding it.
  DicomBytes spill = with_meta();
  spill.element(0x5200, 0x9229, "SQ", "", 16);
  spill.tag(0xFFFE, 0xE000), spill.u32(40);
  spill.element(0x0018, 0x0088, "DS", std::string(32, '1'));
  EXPECT_THAT(spill.check(), HasSubstr("an item running past the end of its sequence"));

  DicomBytes junk = with_meta();
  junk.tag(0x0010, 0x0010), junk.text("\x01\x02"), junk.u16(4), junk.text("abcd");
  EXPECT_THAT(junk.check(), HasSubstr("no value representation"));
}

TEST(DicomLengths, CutPixelDataIsItsOwnError) {
  DicomBytes d = with_meta();
  d.element(0x7FE0, 0x0010, "OW", std::string(100, 'x'), 200);
  EXPECT_THAT(d.check(), HasSubstr("pixel data: f.dcm: truncated: its pixel data needs 200 bytes, the file holds 100"));
  // Of a file read only in part (a header prefix), lengths are checked against the whole file's size.
  EXPECT_NO_THROW(iso::dicom_detail::check_element_lengths(d.b.data(), d.b.size(), d.b.size() + 100, "f.dcm"));
}

// GDCM sizes the pixel data element it stops at in a header read (a 1 KB file claiming 1.5 GB took 1.5 GB): the
// header pass hands it the bytes before that element and a zero-length one instead.
TEST(DicomLengths, HeadersReachGdcmWithoutTheirPixelData) {
  DicomBytes d = with_meta();
  const std::size_t at = d.b.size();
  d.element(0x7FE0, 0x0010, "OW", "PRIMARY", 0x5C4C414E);
  try {
    iso::dicom_detail::check_element_lengths(d.b.data(), d.b.size(), d.b.size(), "f.dcm");
    ADD_FAILURE() << "no error";
  } catch (const iso::dicom_detail::TruncatedPixelData& e) {
    EXPECT_EQ(e.walk.pixel_data, at);
    EXPECT_TRUE(e.walk.explicit_vr);
    const std::string bytes(d.b.begin(), d.b.end());
    const std::string head = iso::dicom_detail::header_without_pixels(bytes, e.walk);
    EXPECT_EQ(head.substr(0, at), bytes.substr(0, at));
    EXPECT_EQ(head.substr(at), std::string("\xE0\x7F\x10\x00OW\0\0\0\0\0\0", 12));
    EXPECT_NO_THROW(iso::dicom_detail::check_element_lengths(reinterpret_cast<const unsigned char*>(head.data()),
                                                             head.size(), head.size(), "head"));
  }
}

TEST(DicomLengths, ImplicitVrIsWalkedByItsTransferSyntax) {
  DicomBytes d;
  d.element(0x0002, 0x0010, "UI", std::string("1.2.840.10008.1.2\0", 18));
  d.tag(0x0008, 0x0060), d.u32(2), d.text("CT");
  d.tag(0x0028, 0x0010), d.u32(2), d.u16(3);
  EXPECT_EQ(d.check(), "(no error)");
  d.tag(0x7FE0, 0x0010), d.u32(1000), d.text("short");
  EXPECT_THAT(d.check(), HasSubstr("truncated: its pixel data needs 1000 bytes"));
}

}  // namespace
