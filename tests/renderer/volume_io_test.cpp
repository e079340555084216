/// Volume loading: sample types and decoding, raw / NRRD / NIfTI round trips through fixture files the tests write,
/// every malformed input giving a VolumeError that says what is wrong, and (Data*) every real volume in ../shared.

#include <array>
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <zlib.h>

#include <algorithm>
#include <atomic>
#include <bit>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <string>
#include <unistd.h>
#include <vector>

#include "iso/volume.h"
#include "support/test_support.h"

namespace fs = std::filesystem;
using ::testing::HasSubstr;

namespace {

using Bytes = std::vector<std::uint8_t>;

/// A fresh folder under the system temp dir, removed with everything in it when the test ends.
class TempDir {
 public:
  TempDir() {
    static std::atomic<int> counter{0};
    path_ = fs::temp_directory_path() /
            ("isowave_volume_io_" + std::to_string(::getpid()) + "_" + std::to_string(counter++));
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() {
    std::error_code ec;
    fs::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  fs::path path_;
};

void write_file(const std::string& path, const Bytes& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), static_cast<std::streamsize>(bytes.size()));
  ASSERT_TRUE(out.good()) << path;
}

/// Writes `bytes` as one gzip member with zlib's gz* API ("ab" appends another member).
void write_gzip(const std::string& path, const Bytes& bytes, const char* mode = "wb") {
  gzFile gz = gzopen(path.c_str(), mode);
  ASSERT_NE(gz, nullptr) << path;
  if (!bytes.empty()) {
    ASSERT_EQ(gzwrite(gz, bytes.data(), static_cast<unsigned>(bytes.size())), static_cast<int>(bytes.size()));
  }
  ASSERT_EQ(gzclose(gz), Z_OK);
}

Bytes read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return Bytes(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

Bytes text_bytes(const std::string& s) { return Bytes(s.begin(), s.end()); }

Bytes concat(Bytes a, const Bytes& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

/// `value` stored as type `t` in the given byte order.
Bytes encode_one(iso::SampleType t, double value, bool big) {
  Bytes b;
  auto store = [&](auto typed) {
    // Sized from the C++ type, so the compiler can see the copy fits.
    std::array<std::uint8_t, sizeof(typed)> raw{};
    std::memcpy(raw.data(), &typed, sizeof(typed));
    if (big != (std::endian::native == std::endian::big)) std::reverse(raw.begin(), raw.end());
    b.assign(raw.begin(), raw.end());
  };
  switch (t) {
    case iso::SampleType::u8: store(static_cast<std::uint8_t>(value)); break;
    case iso::SampleType::i8: store(static_cast<std::int8_t>(value)); break;
    case iso::SampleType::u16: store(static_cast<std::uint16_t>(value)); break;
    case iso::SampleType::i16: store(static_cast<std::int16_t>(value)); break;
    case iso::SampleType::u32: store(static_cast<std::uint32_t>(value)); break;
    case iso::SampleType::i32: store(static_cast<std::int32_t>(value)); break;
    case iso::SampleType::f32: store(static_cast<float>(value)); break;
    case iso::SampleType::f64: store(value); break;
  }
  return b;
}

Bytes encode(iso::SampleType t, const std::vector<double>& values, bool big) {
  Bytes out;
  for (double v : values) out = concat(std::move(out), encode_one(t, v, big));
  return out;
}

/// A 4×3×2 test pattern whose values fit every sample type (small, distinct, some negative for signed types).
std::vector<double> pattern(iso::SampleType t) {
  const bool is_signed = t == iso::SampleType::i8 || t == iso::SampleType::i16 || t == iso::SampleType::i32 ||
                         t == iso::SampleType::f32 || t == iso::SampleType::f64;
  std::vector<double> v;
  for (int n = 0; n < 24; ++n) v.push_back(is_signed ? n * 5 - 60 : n * 5 + 3);
  return v;
}

void expect_samples(const iso::Volume& v, const std::vector<double>& expected) {
  ASSERT_EQ(v.samples.size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) EXPECT_EQ(v.samples[i], static_cast<float>(expected[i])) << i;
}

constexpr iso::SampleType kAllTypes[] = {iso::SampleType::u8,  iso::SampleType::i8,  iso::SampleType::u16,
                                         iso::SampleType::i16, iso::SampleType::u32, iso::SampleType::i32,
                                         iso::SampleType::f32, iso::SampleType::f64};

/// The message of the VolumeError that `fn` throws ("" and a test failure when it throws nothing or another type).
template <typename F>
std::string error_of(F&& fn) {
  try {
    fn();
  } catch (const iso::VolumeError& e) {
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "threw a non-VolumeError: " << e.what();
    return "";
  }
  ADD_FAILURE() << "did not throw";
  return "";
}

/// Attached NRRD: header lines, the blank line, then `data`.
Bytes nrrd_file(const std::string& fields, const Bytes& data) {
  return concat(text_bytes("NRRD0004\n" + fields + "\n"), data);
}

/// A NIfTI-1 single file: 348-byte header, 4 zero extension bytes (vox_offset 352) unless `offset` says more.
struct NiftiSpec {
  bool big = false;
  std::vector<short> dim = {3, 4, 3, 2, 1, 1, 1, 1};
  short datatype = 4;
  short bitpix = 16;
  std::array<float, 3> pixdim = {1.0f, 1.0f, 1.0f};
  float slope = 0.0f, inter = 0.0f;
  float vox_offset = 352.0f;
  const char* magic = "n+1";
  float qfac = 1.0f;
  short qform_code = 0, sform_code = 0;
  std::array<float, 6> quatern{};  ///< quatern_b, _c, _d, qoffset_x, _y, _z
  std::array<float, 12> srow{};    ///< srow_x, srow_y, srow_z
};

Bytes nifti_file(const NiftiSpec& s, const Bytes& data) {
  Bytes h(static_cast<std::size_t>(s.vox_offset), 0);
  auto put = [&](std::size_t at, auto value) {
    Bytes b(sizeof(value));
    std::memcpy(b.data(), &value, sizeof(value));
    if (s.big != (std::endian::native == std::endian::big)) std::reverse(b.begin(), b.end());
    std::copy(b.begin(), b.end(), h.begin() + static_cast<std::ptrdiff_t>(at));
  };
  put(0, std::int32_t{348});
  for (std::size_t i = 0; i < 8; ++i) put(40 + 2 * i, static_cast<std::int16_t>(s.dim[i]));
  put(70, static_cast<std::int16_t>(s.datatype));
  put(72, static_cast<std::int16_t>(s.bitpix));
  put(76, s.qfac);  // pixdim[0]
  for (std::size_t i = 0; i < 3; ++i) put(80 + 4 * i, s.pixdim[i]);
  put(108, s.vox_offset);
  put(112, s.slope);
  put(116, s.inter);
  put(252, static_cast<std::int16_t>(s.qform_code));
  put(254, static_cast<std::int16_t>(s.sform_code));
  for (std::size_t i = 0; i < 6; ++i) put(256 + 4 * i, s.quatern[i]);
  for (std::size_t i = 0; i < 12; ++i) put(280 + 4 * i, s.srow[i]);
  std::memcpy(h.data() + 344, s.magic, 4);
  return concat(h, data);
}

}  // namespace

// ---- sample types and decoding ----

TEST(VolumeIo, SampleTypeNamesRoundTrip) {
  for (iso::SampleType t : kAllTypes) {
    EXPECT_EQ(iso::parse_sample_type(iso::to_string(t)), t);
    EXPECT_EQ(iso::sample_size(t), iso::to_string(t).find("64") != std::string::npos ? 8u
                                   : iso::to_string(t).find("32") != std::string::npos ? 4u
                                   : iso::to_string(t).find("16") != std::string::npos ? 2u : 1u);
  }
  // NRRD's spellings and C names
  EXPECT_EQ(iso::parse_sample_type("unsigned char"), iso::SampleType::u8);
  EXPECT_EQ(iso::parse_sample_type("uchar"), iso::SampleType::u8);
  EXPECT_EQ(iso::parse_sample_type("signed char"), iso::SampleType::i8);
  EXPECT_EQ(iso::parse_sample_type("short int"), iso::SampleType::i16);
  EXPECT_EQ(iso::parse_sample_type("Unsigned  Short"), iso::SampleType::u16);
  EXPECT_EQ(iso::parse_sample_type("uint"), iso::SampleType::u32);
  EXPECT_EQ(iso::parse_sample_type("int"), iso::SampleType::i32);
  EXPECT_EQ(iso::parse_sample_type("float"), iso::SampleType::f32);
  EXPECT_EQ(iso::parse_sample_type("double"), iso::SampleType::f64);
  EXPECT_THAT(error_of([] { iso::parse_sample_type("int64"); }), HasSubstr("accepted: uint8"));
}

TEST(VolumeIo, DecodesEveryTypeInBothByteOrders) {
  for (iso::SampleType t : kAllTypes) {
    for (bool big : {false, true}) {
      const std::vector<double> values = pattern(t);
      const Bytes bytes = encode(t, values, big);
      const std::vector<float> out = iso::decode_samples(bytes.data(), bytes.size(), values.size(), t,
                                                         big ? iso::Endian::big : iso::Endian::little, "test");
      ASSERT_EQ(out.size(), values.size());
      for (std::size_t i = 0; i < values.size(); ++i)
        EXPECT_EQ(out[i], static_cast<float>(values[i])) << iso::to_string(t) << (big ? " be " : " le ") << i;
    }
  }
  // Extremes that a sign or width mistake would get wrong.
  const Bytes u16 = encode(iso::SampleType::u16, {65535}, true);
  EXPECT_EQ(iso::decode_samples(u16.data(), 2, 1, iso::SampleType::u16, iso::Endian::big, "t")[0], 65535.0f);
  const Bytes i32 = encode(iso::SampleType::i32, {-2147483648.0}, false);
  EXPECT_EQ(iso::decode_samples(i32.data(), 4, 1, iso::SampleType::i32, iso::Endian::little, "t")[0], -2147483648.0f);
}

TEST(VolumeIo, DecodeRejectsShortBuffer) {
  const Bytes b(7, 0);
  EXPECT_THAT(error_of([&] { iso::decode_samples(b.data(), 7, 4, iso::SampleType::i16, iso::Endian::little, "buf"); }),
              HasSubstr("buf: expected 4 int16 samples"));
}

TEST(VolumeIo, ValueRange) {
  iso::Volume v;
  EXPECT_EQ(v.value_range(), (std::array<float, 2>{0.0f, 0.0f}));
  v.samples = {3.0f, -1.5f, 7.25f, 0.0f};
  EXPECT_EQ(v.value_range(), (std::array<float, 2>{-1.5f, 7.25f}));
}

// ---- raw ----

TEST(VolumeIo, RawFromFileNameBothEndiansAndTypes) {
  TempDir dir;
  for (iso::SampleType t : kAllTypes) {
    for (const char* suffix : {"le", "be", ""}) {
      const bool big = std::string(suffix) == "be";
      const std::string path = dir.file("vol_4x3x2_" + iso::to_string(t) + suffix + ".raw");
      write_file(path, encode(t, pattern(t), big));
      const iso::Volume v = iso::load_volume(path);
      EXPECT_EQ(v.dims, (std::array<int, 3>{4, 3, 2}));
      EXPECT_EQ(v.spacing, (std::array<double, 3>{1, 1, 1}));
      EXPECT_EQ(v.source, path);
      expect_samples(v, pattern(t));
    }
  }
}

TEST(VolumeIo, RawGzipWithProgress) {
  TempDir dir;
  const std::string path = dir.file("ct_head_4x3x2_int16le_extra.raw.gz");
  write_gzip(path, encode(iso::SampleType::i16, pattern(iso::SampleType::i16), false));
  std::vector<double> reports;
  const iso::Volume v = iso::load_volume(path, {}, [&](double f) { reports.push_back(f); });
  expect_samples(v, pattern(iso::SampleType::i16));
  ASSERT_FALSE(reports.empty());
  for (std::size_t i = 1; i < reports.size(); ++i) EXPECT_GE(reports[i], reports[i - 1]);
  EXPECT_DOUBLE_EQ(reports.back(), 1.0);
}

// A gzip bomb stops at LoadOptions::max_bytes (the server's memory budget) instead of taking the machine's memory.
TEST(VolumeIo, InflatingStopsAtTheLoadLimit) {
  TempDir dir;
  const std::string path = dir.file("bomb_256x256x64_uint8.raw.gz");
  write_gzip(path, Bytes(std::size_t{256} * 256 * 64, 0));  // 4 MiB of zeros: about 4 KiB compressed
  iso::LoadOptions small;
  small.max_bytes = std::uint64_t{1} << 20;
  EXPECT_THAT(error_of([&] { iso::load_volume(path, small); }), HasSubstr("inflates past 1 MiB"));
  iso::LoadOptions enough;
  enough.max_bytes = std::uint64_t{4} << 20;
  EXPECT_EQ(iso::load_volume(path, enough).voxel_count(), std::size_t{256} * 256 * 64);
}

// A volume a client sent may not name another file for its data (the server would read it for them).
TEST(VolumeIo, DetachedNrrdDataFileCanBeRefused) {
  TempDir dir;
  write_file(dir.file("secret.raw"), Bytes(8, 7));
  write_file(dir.file("up.nhdr"), text_bytes("NRRD0004\ntype: uint8\ndimension: 3\nsizes: 2 2 2\nencoding: raw\n"
                                            "data file: secret.raw\n\n"));
  EXPECT_EQ(iso::load_volume(dir.file("up.nhdr")).voxel_count(), 8u);
  iso::LoadOptions upload;
  upload.allow_data_file = false;
  EXPECT_THAT(error_of([&] { iso::load_volume(dir.file("up.nhdr"), upload); }), HasSubstr("names a detached data file"));
}

TEST(VolumeIo, ConcatenatedGzipMembers) {
  TempDir dir;
  const std::string path = dir.file("two_4x3x2_uint8.raw.gz");
  const std::vector<double> values = pattern(iso::SampleType::u8);
  const Bytes all = encode(iso::SampleType::u8, values, false);
  write_gzip(path, Bytes(all.begin(), all.begin() + 10));
  write_gzip(path, Bytes(all.begin() + 10, all.end()), "ab");
  expect_samples(iso::load_volume(path), values);
}

TEST(VolumeIo, OptionsOverrideTheName) {
  TempDir dir;
  // The name says uint8 4x3x2; the options say big-endian uint16 3x2x2 with a spacing.
  const std::string path = dir.file("wrong_4x3x2_uint8.raw");
  std::vector<double> ramp;
  for (int i = 0; i < 12; ++i) ramp.push_back(1000 + i);
  write_file(path, encode(iso::SampleType::u16, ramp, true));
  iso::LoadOptions opts;
  opts.dims = std::array<int, 3>{3, 2, 2};
  opts.dtype = iso::SampleType::u16;
  opts.endian = iso::Endian::big;
  opts.spacing = std::array<double, 3>{0.5, 0.5, 2.0};
  const iso::Volume v = iso::load_volume(path, opts);
  EXPECT_EQ(v.dims, (std::array<int, 3>{3, 2, 2}));
  EXPECT_EQ(v.spacing, (std::array<double, 3>{0.5, 0.5, 2.0}));
  EXPECT_EQ(v.at(2, 1, 0), 1005.0f);
  // Any file name works when the options say everything.
  const std::string bin = dir.file("scan.bin");
  write_file(bin, encode(iso::SampleType::u16, ramp, true));
  EXPECT_EQ(iso::load_volume(bin, opts).at(0, 1, 1), 1009.0f);
}

TEST(VolumeIo, RawErrorsExplainThemselves) {
  TempDir dir;
  const std::string wrong = dir.file("short_4x3x2_int16le.raw");
  write_file(wrong, Bytes(40, 0));
  EXPECT_THAT(error_of([&] { iso::load_volume(wrong); }),
              HasSubstr(wrong + ": expected 4×3×2×2 bytes = 48 bytes but the file holds 40 bytes"));

  const std::string unknown = dir.file("odd_4x3x2_int17le.raw");
  write_file(unknown, Bytes(48, 0));
  const std::string unknown_msg = error_of([&] { iso::load_volume(unknown); });
  EXPECT_THAT(unknown_msg, HasSubstr("int17le"));
  EXPECT_THAT(unknown_msg, HasSubstr("accepted: uint8, int8, uint16"));

  const std::string nodims = dir.file("mystery.raw");
  write_file(nodims, Bytes(48, 0));
  const std::string nodims_msg = error_of([&] { iso::load_volume(nodims); });
  EXPECT_THAT(nodims_msg, HasSubstr("mystery.raw: no dimensions"));
  EXPECT_THAT(nodims_msg, HasSubstr("--dims"));
  EXPECT_THAT(nodims_msg, HasSubstr("--dtype"));

  const std::string notype = dir.file("mystery_4x3x2.raw");
  write_file(notype, Bytes(48, 0));
  EXPECT_THAT(error_of([&] { iso::load_volume(notype); }), HasSubstr("--dtype"));

  EXPECT_THAT(error_of([&] { iso::load_volume(dir.file("missing_4x3x2_uint8.raw")); }),
              HasSubstr("missing_4x3x2_uint8.raw: cannot open file (No such file or directory)"));
  // A missing file is reported as missing even when its name would not parse.
  EXPECT_THAT(error_of([&] { iso::load_volume(dir.file("scan.raw")); }),
              HasSubstr("scan.raw: cannot open file (No such file or directory)"));
  // A folder is read as a DICOM series; one without DICOM images says so.
  EXPECT_THAT(error_of([&] { iso::load_volume(dir.file("")); }), HasSubstr("a folder without any DICOM image"));
  write_file(dir.file("what.xyz"), Bytes(24, 0));
  EXPECT_THAT(error_of([&] { iso::load_volume(dir.file("what.xyz")); }), HasSubstr("unknown volume format"));
}

TEST(VolumeIo, RejectsBadShapesAndSpacing) {
  TempDir dir;
  const std::string flat = dir.file("flat_4x1x2_uint8.raw");
  write_file(flat, Bytes(8, 0));
  EXPECT_THAT(error_of([&] { iso::load_volume(flat); }), HasSubstr("at least 2 samples"));

  const std::string ok = dir.file("ok_4x3x2_uint8.raw");
  write_file(ok, Bytes(24, 0));
  iso::LoadOptions huge;
  huge.dims = std::array<int, 3>{2048, 2048, 2048};
  EXPECT_THAT(error_of([&] { iso::load_volume(ok, huge); }), HasSubstr("2^31 voxels"));
  for (double bad : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    iso::LoadOptions opts;
    opts.spacing = std::array<double, 3>{1.0, bad, 1.0};
    EXPECT_THAT(error_of([&] { iso::load_volume(ok, opts); }), HasSubstr("must be finite and > 0")) << bad;
  }
  EXPECT_THAT(error_of([] { iso::check_dims({2, 2, 0}, "x"); }), HasSubstr("x: dimensions 2×2×0"));
}

TEST(VolumeIo, GzipDamageIsReportedNotCrashed) {
  TempDir dir;
  // Poorly compressible content so the stream is long enough to cut in the middle.
  Bytes content(64 * 64 * 8);
  std::uint32_t state = 12345;
  for (auto& b : content) b = static_cast<std::uint8_t>((state = state * 1664525u + 1013904223u) >> 24);
  const std::string good = dir.file("noise_64x64x8_uint8.raw.gz");
  write_gzip(good, content);
  const Bytes gz = read_file(good);
  ASSERT_EQ(iso::read_file_bytes(good), content);

  const std::string cut = dir.file("cut_64x64x8_uint8.raw.gz");
  write_file(cut, Bytes(gz.begin(), gz.begin() + static_cast<std::ptrdiff_t>(gz.size() / 2)));
  EXPECT_THAT(error_of([&] { iso::load_volume(cut); }), HasSubstr(cut + ": truncated gzip stream"));
  const std::string no_trailer = dir.file("notrailer_64x64x8_uint8.raw.gz");
  write_file(no_trailer, Bytes(gz.begin(), gz.end() - 4));
  EXPECT_THAT(error_of([&] { iso::load_volume(no_trailer); }), HasSubstr("truncated gzip stream"));

  Bytes bad_crc = gz;
  bad_crc[gz.size() - 8] ^= 0xff;  // the CRC-32 in the trailer
  const std::string crc = dir.file("crc_64x64x8_uint8.raw.gz");
  write_file(crc, bad_crc);
  EXPECT_THAT(error_of([&] { iso::load_volume(crc); }), HasSubstr(crc + ": corrupt gzip stream"));

  const std::string junk = dir.file("junk_64x64x8_uint8.raw.gz");
  write_file(junk, concat(gz, text_bytes("junk")));
  EXPECT_THAT(error_of([&] { iso::load_volume(junk); }), HasSubstr("trailing garbage"));
  const std::string padded = dir.file("padded_64x64x8_uint8.raw.gz");
  write_file(padded, concat(gz, Bytes(16, 0)));
  EXPECT_EQ(iso::load_volume(padded).samples.size(), content.size());

  const std::string header_only = dir.file("hdr_64x64x8_uint8.raw.gz");
  write_file(header_only, Bytes(gz.begin(), gz.begin() + 2));
  EXPECT_THAT(error_of([&] { iso::load_volume(header_only); }), HasSubstr("truncated gzip stream"));
}

// ---- NRRD ----

TEST(VolumeIo, NrrdAttachedRawBigEndian) {
  TempDir dir;
  const std::string path = dir.file("a.nrrd");
  const auto values = pattern(iso::SampleType::i16);
  write_file(path, nrrd_file("# a comment\ntype: short\ndimension: 3\nsizes: 4 3 2\nendian: big\nencoding: raw\n"
                             "spacings: 0.5 0.75 2\nkey:=value: with colons\ncontent: test\n",
                             encode(iso::SampleType::i16, values, true)));
  const iso::Volume v = iso::load_volume(path);
  EXPECT_EQ(v.dims, (std::array<int, 3>{4, 3, 2}));
  EXPECT_EQ(v.spacing, (std::array<double, 3>{0.5, 0.75, 2.0}));
  expect_samples(v, values);
}

TEST(VolumeIo, NrrdAttachedGzipWithSpaceDirections) {
  TempDir dir;
  const std::string path = dir.file("b.nrrd");
  const auto values = pattern(iso::SampleType::f32);
  const std::string gz_path = dir.file("payload.gz");
  write_gzip(gz_path, encode(iso::SampleType::f32, values, false));
  write_file(path, nrrd_file("type: float\r\ndimension: 3\r\nspace: left-posterior-superior\r\nsizes: 4 3 2\r\n"
                             "space directions: (0,0,-3) (0.6,0.8,0) (0,1.5,0)\r\nendian: little\r\nencoding: gzip\r\n",
                             read_file(gz_path)));
  const iso::Volume v = iso::load_volume(path);
  EXPECT_EQ(v.dims, (std::array<int, 3>{4, 3, 2}));
  EXPECT_DOUBLE_EQ(v.spacing[0], 3.0);
  EXPECT_DOUBLE_EQ(v.spacing[1], 1.0);
  EXPECT_DOUBLE_EQ(v.spacing[2], 1.5);
  expect_samples(v, values);
}

TEST(VolumeIo, NrrdDetachedHeaders) {
  TempDir dir;
  fs::create_directories(dir.file("sub"));
  const auto values = pattern(iso::SampleType::u16);
  // gzip data in a sibling folder, named relative to the header's folder
  write_gzip(dir.file("sub/data.raw.gz"), encode(iso::SampleType::u16, values, false));
  write_file(dir.file("g.nhdr"), text_bytes("NRRD0005\ntype: unsigned short\ndimension: 3\nsizes: 4 3 2\n"
                                            "endian: little\nencoding: gz\ndata file: sub/data.raw.gz\n"));
  expect_samples(iso::load_volume(dir.file("g.nhdr")), values);
  // raw data behind 5 junk bytes found with byte skip -1 (data at the end of the file); a 4-D file with a
  // leading size-1 axis
  write_file(dir.file("sub/data.bin"), concat(text_bytes("JUNK!"), encode(iso::SampleType::u16, values, true)));
  write_file(dir.file("r.nhdr"), text_bytes("NRRD0004\ntype: uint16\ndimension: 4\nsizes: 1 4 3 2\nendian: big\n"
                                            "encoding: raw\nbyte skip: -1\nspacings: nan 2 3 4\n"
                                            "datafile: sub/data.bin\n"));
  const iso::Volume v = iso::load_volume(dir.file("r.nhdr"));
  EXPECT_EQ(v.dims, (std::array<int, 3>{4, 3, 2}));
  EXPECT_EQ(v.spacing, (std::array<double, 3>{2, 3, 4}));
  expect_samples(v, values);
  // the options' spacing wins over the header's
  iso::LoadOptions opts;
  opts.spacing = std::array<double, 3>{7, 8, 9};
  EXPECT_EQ(iso::load_volume(dir.file("r.nhdr"), opts).spacing, (std::array<double, 3>{7, 8, 9}));
}

TEST(VolumeIo, NrrdEveryTypeSpelling) {
  TempDir dir;
  const std::map<std::string, iso::SampleType> spellings = {
      {"uchar", iso::SampleType::u8},         {"unsigned char", iso::SampleType::u8}, {"uint8_t", iso::SampleType::u8},
      {"signed char", iso::SampleType::i8},   {"int8", iso::SampleType::i8},          {"short", iso::SampleType::i16},
      {"short int", iso::SampleType::i16},    {"signed short", iso::SampleType::i16}, {"int16", iso::SampleType::i16},
      {"ushort", iso::SampleType::u16},       {"unsigned short", iso::SampleType::u16},
      {"uint16", iso::SampleType::u16},       {"int", iso::SampleType::i32},          {"int32", iso::SampleType::i32},
      {"uint", iso::SampleType::u32},         {"uint32", iso::SampleType::u32},       {"float", iso::SampleType::f32},
      {"double", iso::SampleType::f64}};
  int n = 0;
  for (const auto& [name, type] : spellings) {
    // (Appending step by step avoids GCC 12's false -Wrestrict on "literal" + std::string.)
    std::string file = std::to_string(n++);
    file.insert(0, 1, 't');
    file += ".nrrd";
    const std::string path = dir.file(file);
    write_file(path, nrrd_file("type: " + name + "\ndimension: 3\nsizes: 4 3 2\nendian: big\nencoding: raw\n",
                               encode(type, pattern(type), true)));
    expect_samples(iso::load_volume(path), pattern(type));
  }
}

TEST(VolumeIo, NrrdErrorsNameTheField) {
  TempDir dir;
  const Bytes data = encode(iso::SampleType::u8, pattern(iso::SampleType::u8), false);
  auto message = [&](const std::string& name, const Bytes& content) {
    write_file(dir.file(name), content);
    return error_of([&] { iso::load_volume(dir.file(name)); });
  };
  const std::string base = "type: uint8\ndimension: 3\nsizes: 4 3 2\n";
  EXPECT_THAT(message("magic.nrrd", concat(text_bytes("NRRX0004\n" + base + "encoding: raw\n\n"), data)),
              HasSubstr("magic.nrrd: not a NRRD file (bad magic"));
  EXPECT_THAT(message("ascii.nrrd", nrrd_file(base + "encoding: ascii\n", text_bytes("1 2 3"))),
              HasSubstr("unsupported NRRD field \"encoding: ascii\""));
  EXPECT_THAT(message("bz.nrrd", nrrd_file(base + "encoding: bzip2\n", data)), HasSubstr("\"encoding: bzip2\""));
  EXPECT_THAT(message("hex.nrrd", nrrd_file(base + "encoding: hex\n", data)), HasSubstr("\"encoding: hex\""));
  EXPECT_THAT(message("dim2.nrrd", nrrd_file("type: uint8\ndimension: 2\nsizes: 4 6\nencoding: raw\n", data)),
              HasSubstr("NRRD dimension 2 is not supported"));
  EXPECT_THAT(message("dim4.nrrd", nrrd_file("type: uint8\ndimension: 4\nsizes: 2 2 3 2\nencoding: raw\n", data)),
              HasSubstr("dimension 4"));
  EXPECT_THAT(message("sizes.nrrd", nrrd_file("type: uint8\ndimension: 3\nsizes: 4 3\nencoding: raw\n", data)),
              HasSubstr("\"sizes\" has 2 entries"));
  EXPECT_THAT(message("nosizes.nrrd", nrrd_file("type: uint8\ndimension: 3\nencoding: raw\n", data)),
              HasSubstr("lacks the required field \"sizes\""));
  EXPECT_THAT(message("type.nrrd", nrrd_file("type: int64\ndimension: 3\nsizes: 4 3 2\nencoding: raw\n", data)),
              HasSubstr("NRRD field \"type\""));
  EXPECT_THAT(message("short.nrrd", nrrd_file(base + "encoding: raw\n", Bytes(data.begin(), data.end() - 1))),
              HasSubstr("NRRD data too short"));
  EXPECT_THAT(message("list.nhdr", text_bytes("NRRD0004\n" + base + "encoding: raw\ndata file: LIST\n")),
              HasSubstr("\"data file: LIST\""));
  EXPECT_THAT(message("lines.nrrd", nrrd_file(base + "encoding: raw\nline skip: 2\n", data)),
              HasSubstr("\"line skip: 2\""));
  EXPECT_THAT(message("nodata.nhdr", text_bytes("NRRD0004\n" + base + "encoding: raw\n")), HasSubstr("no data"));
  EXPECT_THAT(message("gone.nhdr", text_bytes("NRRD0004\n" + base + "encoding: raw\ndata file: gone.raw\n")),
              HasSubstr("gone.raw: cannot open file"));
  EXPECT_THAT(message("badgz.nrrd", nrrd_file(base + "encoding: gzip\n", Bytes{0x1f, 0x8b, 8, 0})),
              HasSubstr("badgz.nrrd: truncated gzip stream"));
  EXPECT_THAT(message("zero.nrrd", nrrd_file(base + "encoding: raw\nspacings: 1 0 1\n", data)),
              HasSubstr("must be finite and > 0"));
}

// ---- NIfTI ----

TEST(VolumeIo, NiftiRoundTripsBothEndians) {
  TempDir dir;
  for (bool big : {false, true}) {
    NiftiSpec s;
    s.big = big;
    s.pixdim = {-1.5f, 2.0f, 0.0f};  // sign dropped, 0 → 1
    const auto values = pattern(iso::SampleType::i16);
    const std::string nii = dir.file(big ? "be.nii" : "le.nii");
    write_file(nii, nifti_file(s, encode(iso::SampleType::i16, values, big)));
    const iso::Volume v = iso::load_volume(nii);
    EXPECT_EQ(v.dims, (std::array<int, 3>{4, 3, 2}));
    EXPECT_EQ(v.spacing, (std::array<double, 3>{1.5, 2.0, 1.0}));
    expect_samples(v, values);
    // the same gzipped
    const std::string gz = nii + ".gz";
    write_gzip(gz, read_file(nii));
    expect_samples(iso::load_volume(gz), values);
  }
}

TEST(VolumeIo, NiftiEveryDatatypeScalingAndOffset) {
  TempDir dir;
  const std::map<short, iso::SampleType> codes = {{2, iso::SampleType::u8},   {4, iso::SampleType::i16},
                                                  {8, iso::SampleType::i32},  {16, iso::SampleType::f32},
                                                  {64, iso::SampleType::f64}, {256, iso::SampleType::i8},
                                                  {512, iso::SampleType::u16}, {768, iso::SampleType::u32}};
  for (const auto& [code, type] : codes) {
    NiftiSpec s;
    s.big = code % 3 == 0;
    s.datatype = code;
    s.bitpix = static_cast<short>(8 * iso::sample_size(type));
    s.dim = {4, 4, 3, 2, 1, 1, 1, 1};  // a one-frame 4-D file
    s.slope = 0.5f;
    s.inter = -3.0f;
    s.vox_offset = 400.0f;  // extensions between header and data
    std::string file = std::to_string(code);
    file.insert(0, 1, 't');
    file += ".nii";
    const std::string path = dir.file(file);
    write_file(path, nifti_file(s, encode(type, pattern(type), s.big)));
    std::vector<double> scaled;
    for (double x : pattern(type)) scaled.push_back(0.5 * x - 3.0);
    expect_samples(iso::load_volume(path), scaled);
  }
  // slope 0 (or NaN) means "no scaling"
  NiftiSpec s;
  s.slope = NAN;
  s.inter = 100.0f;
  const Bytes data = encode(iso::SampleType::i16, pattern(iso::SampleType::i16), false);
  write_file(dir.file("noscale.nii"), nifti_file(s, data));
  expect_samples(iso::load_volume(dir.file("noscale.nii")), pattern(iso::SampleType::i16));
}

// NIfTI's world is RAS (+x right, +y anterior); Volume::orientation is DICOM's LPS, so x and y change sign.
TEST(VolumeIo, NiftiOrientationFromSformElseQformAsLps) {
  TempDir dir;
  const Bytes data(4 * 3 * 2 * 2, 0);
  auto load = [&](const NiftiSpec& s, bool big) {
    NiftiSpec spec = s;
    spec.big = big;
    write_file(dir.file("o.nii"), nifti_file(spec, data));
    return iso::load_volume(dir.file("o.nii"));
  };
  using V = std::array<double, 3>;
  for (bool big : {false, true}) {
    NiftiSpec none;
    EXPECT_FALSE(load(none, big).orientation.has_value());

    // sform: i along RAS -x (towards the patient's left) at 2 mm, j along +z, k along +y; offset (10, 20, 30).
    NiftiSpec sform;
    sform.sform_code = 1;
    sform.srow = {-2, 0, 0, 10, 0, 0, 3, 20, 0, 1.5f, 0, 30};
    auto o = load(sform, big).orientation;
    ASSERT_TRUE(o.has_value());
    EXPECT_EQ(o->axes[0], (V{1, 0, 0}));
    EXPECT_EQ(o->axes[1], (V{0, 0, 1}));
    EXPECT_EQ(o->axes[2], (V{0, -1, 0}));
    EXPECT_EQ(o->origin, (V{-10, -20, 30}));

    // qform: 90° about z (b = c = 0, d = sin 45°), qfac -1 flips k: i → RAS +y, j → RAS -x, k → RAS -z.
    NiftiSpec qform;
    qform.qform_code = 1;
    qform.qfac = -1;
    qform.quatern = {0, 0, static_cast<float>(std::sqrt(0.5)), 1, 2, 3};
    o = load(qform, big).orientation;
    ASSERT_TRUE(o.has_value());
    const V want[3] = {{0, -1, 0}, {1, 0, 0}, {0, 0, -1}};
    for (int n = 0; n < 3; ++n)
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(o->axes[n][c], want[n][c], 1e-6) << "axis " << n << " component " << c;
    EXPECT_EQ(o->origin, (V{-1, -2, 3}));

    // A sheared sform is not a rotation: the qform is used instead.
    NiftiSpec both = qform;
    both.sform_code = 2;
    both.srow = {1, 1, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0};
    o = load(both, big).orientation;
    ASSERT_TRUE(o.has_value());
    EXPECT_NEAR(o->axes[0][1], -1, 1e-6);
  }
}

TEST(DataNiftiOrientation, TemplateLiesRightAnteriorSuperior) {
  // Both MNI templates store i towards the right, j anterior, k superior (srow diagonal +, RAS).
  const std::string path = iso::test::shared_path("data/nifti/avg152T1_RL_nifti.nii.gz");
  if (!std::filesystem::exists(path)) GTEST_SKIP() << path << " is missing";
  const auto v = iso::load_volume(path);
  ASSERT_TRUE(v.orientation.has_value());
  EXPECT_EQ(v.orientation->axes[0], (std::array<double, 3>{-1, 0, 0}));
  EXPECT_EQ(v.orientation->axes[1], (std::array<double, 3>{0, -1, 0}));
  EXPECT_EQ(v.orientation->axes[2], (std::array<double, 3>{0, 0, 1}));
  EXPECT_EQ(v.orientation->origin, (std::array<double, 3>{90, 126, -72}));
}

TEST(VolumeIo, NiftiErrorsExplainThemselves) {
  TempDir dir;
  const Bytes data = encode(iso::SampleType::i16, pattern(iso::SampleType::i16), false);
  auto message = [&](const std::string& name, const Bytes& content) {
    write_file(dir.file(name), content);
    return error_of([&] { iso::load_volume(dir.file(name)); });
  };
  NiftiSpec magic;
  magic.magic = "xyz";
  EXPECT_THAT(message("magic.nii", nifti_file(magic, data)), HasSubstr("magic.nii: not a NIfTI-1 file (bad magic"));
  NiftiSpec pair;
  pair.magic = "ni1";
  EXPECT_THAT(message("pair.nii", nifti_file(pair, data)), HasSubstr("two-file"));
  NiftiSpec rgb;
  rgb.datatype = 128;
  EXPECT_THAT(message("rgb.nii", nifti_file(rgb, data)), HasSubstr("unsupported NIfTI datatype 128 (rgb24)"));
  EXPECT_THAT(message("trunc.nii", nifti_file(NiftiSpec{}, Bytes(data.begin(), data.end() - 2))),
              HasSubstr("truncated NIfTI data"));
  NiftiSpec series;
  series.dim = {4, 4, 3, 2, 5, 1, 1, 1};
  EXPECT_THAT(message("series.nii", nifti_file(series, data)), HasSubstr("dim[4] = 5"));
  NiftiSpec flat;
  flat.dim = {2, 4, 6, 1, 1, 1, 1, 1};
  EXPECT_THAT(message("flat.nii", nifti_file(flat, data)), HasSubstr("dim[0] = 2"));
  NiftiSpec offset;
  offset.vox_offset = 352.0f;
  Bytes low = nifti_file(offset, data);
  const float bad_offset = 10.0f;
  std::memcpy(low.data() + 108, &bad_offset, 4);
  EXPECT_THAT(message("offset.nii", low), HasSubstr("vox_offset"));
  EXPECT_THAT(message("tiny.nii", Bytes(100, 0)), HasSubstr("shorter than the 348-byte header"));
  EXPECT_THAT(message("junk.nii", Bytes(400, 7)), HasSubstr("sizeof_hdr"));
}

// ---- damaged files: every outcome is a volume or a VolumeError, never a crash or another exception ----

TEST(VolumeIo, RandomlyDamagedFilesNeverCrash) {
  TempDir dir;
  const auto values = pattern(iso::SampleType::i16);
  const Bytes data = encode(iso::SampleType::i16, values, false);
  const std::string gz_scratch = dir.file("scratch.gz");
  write_gzip(gz_scratch, data);
  const Bytes gz = read_file(gz_scratch);
  const std::vector<std::pair<std::string, Bytes>> originals = {
      {"f.nii", nifti_file(NiftiSpec{}, data)},
      {"f.nrrd", nrrd_file("type: short\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: gzip\n"
                           "spacings: 1 2 3\n", gz)},
  };
  std::uint32_t state = 2024;
  auto next = [&] { return (state = state * 1664525u + 1013904223u) >> 8; };
  for (const auto& [name, original] : originals) {
    for (int trial = 0; trial < 120; ++trial) {  // files are slow to write on some machines: keep it short
      Bytes damaged = original;
      const int flips = 1 + static_cast<int>(next() % 4);
      for (int f = 0; f < flips; ++f) damaged[next() % damaged.size()] = static_cast<std::uint8_t>(next());
      if (trial % 5 == 0) damaged.resize(next() % damaged.size());
      const std::string path = dir.file(name);
      write_file(path, damaged);
      try {
        const iso::Volume v = iso::load_volume(path);
        EXPECT_EQ(v.samples.size(), v.voxel_count()) << name << " trial " << trial;
      } catch (const iso::VolumeError& e) {
        EXPECT_THAT(e.what(), HasSubstr(name)) << "trial " << trial;
      } catch (const std::exception& e) {
        ADD_FAILURE() << name << " trial " << trial << ": " << e.what();
      }
    }
  }
  // The gzip decoder alone, in memory, many more times.
  for (int trial = 0; trial < 2000; ++trial) {
    Bytes damaged = gz;
    damaged[next() % damaged.size()] = static_cast<std::uint8_t>(next());
    if (trial % 5 == 0) damaged.resize(next() % damaged.size());
    try {
      const Bytes out = iso::gunzip_bytes(damaged.data(), damaged.size(), "mem");
      EXPECT_LE(out.size(), 1u << 20);
    } catch (const iso::VolumeError& e) {
      EXPECT_THAT(e.what(), HasSubstr("mem: "));
    }
  }
}

// ---- synthetic specs through load_volume ----

TEST(VolumeIo, SyntheticSpecs) {
  EXPECT_EQ(iso::load_volume("synth:sphere:16").dims, (std::array<int, 3>{16, 16, 16}));
  EXPECT_EQ(iso::load_volume("synth:sphere").dims, (std::array<int, 3>{64, 64, 64}));
  iso::LoadOptions opts;
  opts.spacing = std::array<double, 3>{1, 2, 3};
  EXPECT_EQ(iso::load_volume("synth:ramp:8", opts).spacing, (std::array<double, 3>{1, 2, 3}));
  EXPECT_THAT(error_of([] { iso::load_volume("synth:sphere:abc"); }), HasSubstr("must be an integer"));
  EXPECT_THAT(error_of([] { iso::load_volume("synth:nothing:8"); }), HasSubstr("unknown synthetic field"));
  EXPECT_THAT(error_of([] { iso::load_volume("synth:sphere:2"); }), HasSubstr("outside [4, 1024]"));
}

// ---- the real volumes in ../shared/data ----

namespace {

struct Expected {
  std::array<int, 3> dims;
  float lo, hi;  ///< the value range SOURCES.md states (or the type's full range where it states none)
};

/// SOURCES.md §A, with the ranges it gives (headsq, embryo, carotid, stent, vispy head, hydrogen orbital).
const std::map<std::string, Expected> kLossless = {
    {"bucky_32x32x32_uint8.raw.gz", {{32, 32, 32}, 0, 255}},
    {"nucleon_41x41x41_uint8.raw.gz", {{41, 41, 41}, 0, 255}},
    {"neghip_64x64x64_uint8.raw.gz", {{64, 64, 64}, 0, 255}},
    {"fuel_64x64x64_uint8.raw.gz", {{64, 64, 64}, 0, 255}},
    {"hydrogen_atom_128x128x128_uint8.raw.gz", {{128, 128, 128}, 0, 255}},
    {"ironprot_68x68x68_uint8.raw.gz", {{68, 68, 68}, 0, 255}},
    {"vtk_headsq_quarter_64x64x93_int16le.raw.gz", {{64, 64, 93}, 0, 3926}},
    {"vtk_headmrvolume_48x62x42_uint8.raw.gz", {{48, 62, 42}, 0, 255}},
    {"volvis_nut_68x41x59_uint8.raw.gz", {{68, 41, 59}, 0, 255}},
    {"volvis_bolt_70x123x66_uint8.raw.gz", {{70, 123, 66}, 0, 255}},
    {"vtk_embryo_256x256x256_uint8.raw.gz", {{256, 256, 256}, 0, 197}},
    {"hydrogen_orbital3d_64x64x64_float32le.raw.gz", {{64, 64, 64}, 0, 1}},
    {"vtk_carotid_76x49x45_float32le.raw.gz", {{76, 49, 45}, 0, 580}},
    {"imageio_stent_128x128x256_int16le.raw.gz", {{128, 128, 256}, 0, 2000}},
    {"vispy_mri_head_256x256x256_uint8.raw.gz", {{256, 256, 256}, 0, 242}},
};

/// Names whose range SOURCES.md states exactly (the others are only bounded by their type).
bool range_is_exact(const std::string& name) {
  for (const char* n : {"headsq", "embryo", "carotid", "stent", "vispy"})
    if (name.find(n) != std::string::npos) return true;
  return false;
}

}  // namespace

TEST(DataVolumeIo, ReadsEveryLosslessVolume) {
  ISO_REQUIRE_SHARED();
  std::size_t seen = 0;
  for (const auto& entry : fs::directory_iterator(iso::test::shared_path("data/lossless"))) {
    const std::string name = entry.path().filename().string();
    SCOPED_TRACE(name);
    const auto it = kLossless.find(name);
    ASSERT_NE(it, kLossless.end()) << "a new volume in lossless/: add its expectations here";
    const iso::Volume v = iso::load_volume(entry.path().string());
    EXPECT_EQ(v.dims, it->second.dims);
    EXPECT_EQ(v.spacing, (std::array<double, 3>{1, 1, 1}));  // raw names carry no spacing
    EXPECT_EQ(v.samples.size(), v.voxel_count());
    const auto range = v.value_range();
    if (range_is_exact(name)) {
      EXPECT_EQ(range[0], it->second.lo);
      EXPECT_EQ(range[1], it->second.hi);
    } else {
      EXPECT_GE(range[0], it->second.lo);
      EXPECT_LE(range[1], it->second.hi);
      EXPECT_GT(range[1], range[0]);
    }
    ++seen;
  }
  EXPECT_EQ(seen, kLossless.size());
}

TEST(DataVolumeIo, StentIsQuantisedTo33Levels) {
  ISO_REQUIRE_SHARED();
  const std::string path = iso::test::shared_path("data/lossless/imageio_stent_128x128x256_int16le.raw.gz");
  const iso::Volume v = iso::load_volume(path);
  // Multiples of 62.5 stored as int16, so each value is k·62.5 to within the integer rounding.
  std::set<float> levels;
  for (float s : v.samples) {
    const double value = s;
    const double level = std::round(value / 62.5);
    ASSERT_LE(std::abs(value - level * 62.5), 0.5) << s;
    levels.insert(s);
  }
  EXPECT_EQ(levels.size(), 33u);
}

TEST(DataVolumeIo, ReadsEveryLossyVolume) {
  ISO_REQUIRE_SHARED();
  const std::map<std::string, std::array<int, 3>> dims = {
      {"foot", {256, 256, 256}},  {"engine", {256, 256, 128}},        {"aneurism", {256, 256, 256}},
      {"lobster", {301, 324, 56}}, {"tooth", {103, 94, 161}},          {"boston_teapot", {256, 256, 178}},
      {"silicium", {98, 34, 34}}, {"marschner_lobb", {41, 41, 41}},    {"blunt_fin", {256, 128, 64}},
      {"shockwave", {64, 64, 512}}, {"frog", {256, 256, 44}}};
  std::size_t seen = 0;
  for (const auto& entry : fs::directory_iterator(iso::test::shared_path("data/lossy_zfp/decoded_uint8"))) {
    const std::string name = entry.path().filename().string();
    SCOPED_TRACE(name);
    // The dataset name is everything before "_<X>x<Y>x<Z>_".
    const std::string dataset = name.substr(0, name.find_first_of("0123456789") - 1);
    ASSERT_TRUE(dims.count(dataset)) << "a new volume in decoded_uint8/: add its dims here";
    const iso::Volume v = iso::load_volume(entry.path().string());
    EXPECT_EQ(v.dims, dims.at(dataset));
    const auto range = v.value_range();
    EXPECT_GE(range[0], 0.0f);
    EXPECT_LE(range[1], 255.0f);
    EXPECT_GT(range[1], range[0]);
    ++seen;
  }
  EXPECT_EQ(seen, dims.size());
}

TEST(DataVolumeIo, ReadsBigEndianNifti) {
  ISO_REQUIRE_SHARED();
  const std::string path = iso::test::shared_path("data/nifti/avg152T1_RL_nifti.nii.gz");
  const Bytes raw = iso::read_file_bytes(path);
  ASSERT_GE(raw.size(), 4u);
  EXPECT_EQ(raw[0], 0u);  // sizeof_hdr 348 stored big-endian: 00 00 01 5c
  EXPECT_EQ(raw[3], 0x5cu);
  const iso::Volume v = iso::load_volume(path);
  EXPECT_EQ(v.dims, (std::array<int, 3>{91, 109, 91}));
  EXPECT_EQ(v.spacing, (std::array<double, 3>{2, 2, 2}));
  const auto range = v.value_range();
  EXPECT_EQ(range[0], 0.0f);
  EXPECT_EQ(range[1], 255.0f);
  // uint8 data: every sample an integer
  for (float s : v.samples) ASSERT_EQ(s, std::round(s));
}

TEST(DataVolumeIo, LargeGzipReportsProgress) {
  ISO_REQUIRE_SHARED();
  std::vector<double> reports;
  const std::string path = iso::test::shared_path("data/lossless/vtk_embryo_256x256x256_uint8.raw.gz");
  const iso::Volume v = iso::load_volume(path, {}, [&](double f) { reports.push_back(f); });
  EXPECT_EQ(v.voxel_count(), 256u * 256u * 256u);
  ASSERT_GE(reports.size(), 2u);  // one per MiB of compressed input
  EXPECT_LT(reports.front(), 1.0);
  EXPECT_DOUBLE_EQ(reports.back(), 1.0);
  for (std::size_t i = 1; i < reports.size(); ++i) EXPECT_GE(reports[i], reports[i - 1]);
}
