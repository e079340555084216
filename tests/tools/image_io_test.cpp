// The command-line tool's writers (tools/isowave/image_io): each file is written, read back with an independent
// decoder (PNG: chunks, CRCs and zlib here; JPEG: TurboJPEG; .npy: the header parsed here) and compared with what
// was written: pixels and values, shapes, row 0 at the top, and an error naming the path when it cannot be written.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <turbojpeg.h>
#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "isowave/image_io.h"

namespace iso {
namespace {

using Bytes = std::vector<std::uint8_t>;
using ::testing::HasSubstr;

// A fresh folder per test, removed afterwards.
class TempDir {
 public:
  TempDir() {
    std::string tmpl = (std::filesystem::temp_directory_path() / "iso_image_io_XXXXXX").string();
    if (!mkdtemp(tmpl.data())) throw std::runtime_error("mkdtemp failed");
    path_ = tmpl;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  std::string file(const std::string& name) const { return (path_ / name).string(); }

 private:
  std::filesystem::path path_;
};

Bytes read_bytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open " + path);
  return Bytes(std::istreambuf_iterator<char>(in), {});
}

std::uint32_t be32(const Bytes& b, std::size_t at) {
  return (std::uint32_t{b[at]} << 24) | (std::uint32_t{b[at + 1]} << 16) | (std::uint32_t{b[at + 2]} << 8) | b[at + 3];
}

// ------------------------------------------------------------------------------------------- a PNG reader

struct Image {
  int width = 0, height = 0;
  Bytes rgb;
};

int paeth(int a, int b, int c) {
  const int p = a + b - c, pa = std::abs(p - a), pb = std::abs(p - b), pc = std::abs(p - c);
  return pa <= pb && pa <= pc ? a : (pb <= pc ? b : c);
}

// 8-bit truecolour, non-interlaced PNG (what write_png promises): checks the signature, every chunk's CRC, IHDR,
// inflates the IDAT stream and undoes all five row filters.
Image read_png(const std::string& path) {
  const Bytes b = read_bytes(path);
  const Bytes signature = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (b.size() < 8 || !std::equal(signature.begin(), signature.end(), b.begin())) throw std::runtime_error("bad signature");
  Image img;
  Bytes idat;
  bool ended = false;
  for (std::size_t pos = 8; pos < b.size() && !ended;) {
    if (pos + 12 > b.size()) throw std::runtime_error("truncated chunk");
    const std::uint32_t len = be32(b, pos);
    const std::string type(reinterpret_cast<const char*>(&b[pos + 4]), 4);
    if (pos + 12 + len > b.size()) throw std::runtime_error("truncated chunk " + type);
    const std::uint32_t crc = static_cast<std::uint32_t>(crc32(0L, &b[pos + 4], len + 4));
    if (crc != be32(b, pos + 8 + len)) throw std::runtime_error("bad CRC in " + type);
    const std::uint8_t* data = &b[pos + 8];
    if (type == "IHDR") {
      if (len != 13) throw std::runtime_error("IHDR length");
      img.width = static_cast<int>(be32(b, pos + 8));
      img.height = static_cast<int>(be32(b, pos + 12));
      if (data[8] != 8 || data[9] != 2 || data[10] != 0 || data[11] != 0 || data[12] != 0)
        throw std::runtime_error("not 8-bit RGB, deflate, no interlace");
    } else if (type == "IDAT") {
      idat.insert(idat.end(), data, data + len);
    } else if (type == "IEND") {
      ended = true;
    }
    pos += 12 + len;
  }
  if (!ended) throw std::runtime_error("no IEND");
  const std::size_t stride = static_cast<std::size_t>(img.width) * 3;
  Bytes raw(static_cast<std::size_t>(img.height) * (stride + 1));
  uLongf raw_len = static_cast<uLongf>(raw.size());
  if (uncompress(raw.data(), &raw_len, idat.data(), static_cast<uLong>(idat.size())) != Z_OK || raw_len != raw.size())
    throw std::runtime_error("IDAT does not inflate to height × (3·width + 1) bytes");
  img.rgb.resize(stride * static_cast<std::size_t>(img.height));
  for (int y = 0; y < img.height; ++y) {
    const std::uint8_t filter = raw[static_cast<std::size_t>(y) * (stride + 1)];
    const std::uint8_t* in = &raw[static_cast<std::size_t>(y) * (stride + 1) + 1];
    std::uint8_t* out = &img.rgb[static_cast<std::size_t>(y) * stride];
    const std::uint8_t* up = y > 0 ? out - stride : nullptr;
    for (std::size_t x = 0; x < stride; ++x) {
      const int a = x >= 3 ? out[x - 3] : 0, u = up ? up[x] : 0, c = up && x >= 3 ? up[x - 3] : 0;
      int pred = 0;
      switch (filter) {
        case 0: pred = 0; break;
        case 1: pred = a; break;
        case 2: pred = u; break;
        case 3: pred = (a + u) / 2; break;
        case 4: pred = paeth(a, u, c); break;
        default: throw std::runtime_error("bad filter type");
      }
      out[x] = static_cast<std::uint8_t>(in[x] + pred);
    }
  }
  return img;
}

Image decode_jpeg(const std::string& path) {
  const Bytes b = read_bytes(path);
  std::unique_ptr<void, int (*)(tjhandle)> tj(tjInitDecompress(), tjDestroy);
  if (!tj) throw std::runtime_error("tjInitDecompress failed");
  int w = 0, h = 0, subsamp = 0, colorspace = 0;
  auto* jpeg = const_cast<unsigned char*>(b.data());
  if (tjDecompressHeader3(tj.get(), jpeg, static_cast<unsigned long>(b.size()), &w, &h, &subsamp, &colorspace) != 0)
    throw std::runtime_error(std::string("not a JPEG: ") + tjGetErrorStr2(tj.get()));
  Image img{w, h, Bytes(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3)};
  if (tjDecompress2(tj.get(), jpeg, static_cast<unsigned long>(b.size()), img.rgb.data(), w, 0, h, TJPF_RGB, 0) != 0)
    throw std::runtime_error(std::string("JPEG decoding failed: ") + tjGetErrorStr2(tj.get()));
  return img;
}

// ------------------------------------------------------------------------------------------- test images

// Random pixels: any mistake in stride, channel order or row order shows.
Bytes random_rgb(int w, int h, unsigned seed) {
  std::mt19937 rng(seed);
  Bytes rgb(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3);
  for (auto& v : rgb) v = static_cast<std::uint8_t>(rng());
  return rgb;
}

// A smooth image JPEG keeps well: red rises left to right, green top to bottom, blue is constant; the top
// quarter is a white band so that row order cannot be mistaken.
Bytes smooth_rgb(int w, int h) {
  Bytes rgb(static_cast<std::size_t>(w) * static_cast<std::size_t>(h) * 3);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      std::uint8_t* p = &rgb[(static_cast<std::size_t>(y) * w + x) * 3];
      const bool band = y < h / 4;
      p[0] = band ? 255 : static_cast<std::uint8_t>(40 + 150 * x / (w - 1));
      p[1] = band ? 255 : static_cast<std::uint8_t>(30 + 120 * y / (h - 1));
      p[2] = band ? 255 : 60;
    }
  return rgb;
}

TEST(ImageIo, PngRoundTripsEveryPixel) {
  TempDir dir;
  for (auto [w, h] : {std::pair{37, 23}, std::pair{1, 1}, std::pair{1, 9}, std::pair{64, 2}}) {
    const Bytes rgb = random_rgb(w, h, static_cast<unsigned>(w * 100 + h));
    const std::string path = dir.file("r" + std::to_string(w) + "x" + std::to_string(h) + ".png");
    write_png(path, w, h, rgb);
    const Image img = read_png(path);
    EXPECT_EQ(img.width, w);
    EXPECT_EQ(img.height, h);
    EXPECT_TRUE(img.rgb == rgb) << w << "x" << h;
  }
}

TEST(ImageIo, PngRowZeroIsTheTopRow) {
  TempDir dir;
  // 2×3: row 0 red, row 1 green, row 2 blue; within row 0, the second pixel white.
  const Bytes rgb = {255, 0, 0, 255, 255, 255, 0, 255, 0, 0, 255, 0, 0, 0, 255, 0, 0, 255};
  write_image(dir.file("rows.png"), 2, 3, rgb);
  const Image img = read_png(dir.file("rows.png"));
  ASSERT_EQ(img.width, 2);
  ASSERT_EQ(img.height, 3);
  EXPECT_EQ(img.rgb, rgb);
  // The first IDAT row (the first one a viewer draws at the top) is row 0: red, then white.
  EXPECT_EQ(img.rgb[0], 255);
  EXPECT_EQ(img.rgb[1], 0);
  EXPECT_EQ(img.rgb[3], 255);
}

TEST(ImageIo, JpegDecodesToTheImageWithinCompressionError) {
  TempDir dir;
  const int w = 96, h = 64;
  const Bytes rgb = smooth_rgb(w, h);
  for (const char* name : {"a.jpg", "b.jpeg"}) {
    write_image(dir.file(name), w, h, rgb, 95);
    const Image img = decode_jpeg(dir.file(name));
    ASSERT_EQ(img.width, w);
    ASSERT_EQ(img.height, h);
    double sum = 0;
    int worst = 0;
    for (std::size_t i = 0; i < rgb.size(); ++i) {
      const int d = std::abs(int{img.rgb[i]} - int{rgb[i]});
      sum += d;
      worst = std::max(worst, d);
    }
    EXPECT_LT(sum / static_cast<double>(rgb.size()), 2.0) << name;
    EXPECT_LT(worst, 40) << name;  // 4:2:0 chroma at the band's edge
    // Row order: the white band is on top, the last row is the dark gradient's bottom.
    const auto pixel = [&](int x, int y, int ch) { return int{img.rgb[(static_cast<std::size_t>(y) * w + x) * 3 + ch]}; };
    EXPECT_GT(pixel(w / 2, 2, 2), 240) << name;
    EXPECT_LT(pixel(w / 2, h - 3, 2), 90) << name;
    EXPECT_GT(pixel(w - 3, h - 3, 0), pixel(2, h - 3, 0) + 100) << name << ": red rises to the right";
  }
  // encode_jpeg is what write_jpeg writes.
  write_jpeg(dir.file("c.jpg"), w, h, rgb, 80);
  EXPECT_EQ(read_bytes(dir.file("c.jpg")), encode_jpeg(w, h, rgb, 80));
  // Lower quality, smaller file.
  EXPECT_LT(encode_jpeg(w, h, random_rgb(w, h, 7), 20).size(), encode_jpeg(w, h, random_rgb(w, h, 7), 95).size());
}

// ------------------------------------------------------------------------------------------------- .npy

struct Npy {
  std::string header;  // the dictionary text, padding and newline included
  std::vector<float> values;
};

// Version 1.0: magic, version, little-endian header length, then the header, padded so that the data start at
// a multiple of 64.
Npy read_npy_f32(const std::string& path) {
  const Bytes b = read_bytes(path);
  if (b.size() < 10 || std::memcmp(b.data(), "\x93NUMPY", 6) != 0) throw std::runtime_error("bad magic");
  if (b[6] != 1 || b[7] != 0) throw std::runtime_error("not version 1.0");
  const std::size_t len = b[8] | (std::size_t{b[9]} << 8);
  if (10 + len > b.size()) throw std::runtime_error("header past the end");
  Npy n;
  n.header.assign(reinterpret_cast<const char*>(&b[10]), len);
  const std::size_t data = 10 + len;
  if (data % 64 != 0) throw std::runtime_error("data not aligned to 64 bytes");
  if ((b.size() - data) % 4 != 0) throw std::runtime_error("data not whole float32s");
  n.values.resize((b.size() - data) / 4);
  std::memcpy(n.values.data(), &b[data], b.size() - data);  // '<f4' on a little-endian host
  return n;
}

std::string dictionary(const std::string& header) { return header.substr(0, header.find('}') + 1); }

TEST(ImageIo, NpyHeaderShapeAndValuesRoundTrip) {
  TempDir dir;
  // H×W depth with +inf for "no hit", NaN, −0 and denormals: the bits must survive.
  std::vector<float> depth = {1.5f, std::numeric_limits<float>::infinity(), -0.0f, 3.25e-3f,
                              std::numeric_limits<float>::denorm_min(), std::nanf(""), 1e30f, -7.0f,
                              0.0f, 2.0f, 4.0f, 8.0f};
  write_npy(dir.file("d.npy"), {3, 4}, depth);
  Npy n = read_npy_f32(dir.file("d.npy"));
  EXPECT_EQ(dictionary(n.header), "{'descr': '<f4', 'fortran_order': False, 'shape': (3, 4), }");
  EXPECT_EQ(n.header.back(), '\n');
  EXPECT_EQ(n.header.find_first_not_of(' ', dictionary(n.header).size()), n.header.size() - 1) << "spaces, then '\\n'";
  ASSERT_EQ(n.values.size(), depth.size());
  EXPECT_EQ(std::memcmp(n.values.data(), depth.data(), depth.size() * 4), 0) << "row 0 first, bit for bit";

  // H×W×3 normals and a 1-D array (a one-element tuple needs its comma).
  std::vector<float> normals(2 * 5 * 3);
  for (std::size_t i = 0; i < normals.size(); ++i) normals[i] = static_cast<float>(i) * 0.5f - 3.0f;
  write_npy(dir.file("n.npy"), {2, 5, 3}, normals);
  n = read_npy_f32(dir.file("n.npy"));
  EXPECT_EQ(dictionary(n.header), "{'descr': '<f4', 'fortran_order': False, 'shape': (2, 5, 3), }");
  EXPECT_EQ(n.values, normals);
  write_npy(dir.file("v.npy"), {4}, std::vector<float>{1, 2, 3, 4});
  n = read_npy_f32(dir.file("v.npy"));
  EXPECT_EQ(dictionary(n.header), "{'descr': '<f4', 'fortran_order': False, 'shape': (4,), }");
  EXPECT_EQ(n.values, (std::vector<float>{1, 2, 3, 4}));
}

// ------------------------------------------------------------------------------------------------- errors

std::string error_of(const std::function<void()>& write) {
  try {
    write();
  } catch (const std::runtime_error& e) {
    return e.what();
  }
  return "(no error)";
}

TEST(ImageIo, AnUnwritablePathIsAnErrorNamingIt) {
  const std::string missing = "/nonexistent-iso-folder/out";
  const Bytes rgb = random_rgb(4, 4, 1);
  EXPECT_THAT(error_of([&] { write_png(missing + ".png", 4, 4, rgb); }), HasSubstr(missing + ".png"));
  EXPECT_THAT(error_of([&] { write_jpeg(missing + ".jpg", 4, 4, rgb, 90); }), HasSubstr(missing + ".jpg"));
  EXPECT_THAT(error_of([&] { write_image(missing + ".jpeg", 4, 4, rgb); }), HasSubstr(missing + ".jpeg"));
  EXPECT_THAT(error_of([&] { write_npy(missing + ".npy", {2, 2}, std::vector<float>{1, 2, 3, 4}); }), HasSubstr(missing + ".npy"));
  TempDir dir;  // a folder is not a file either
  EXPECT_THAT(error_of([&] { write_png(dir.file(""), 4, 4, rgb); }), HasSubstr("cannot open"));
}

TEST(ImageIo, RejectsBadArguments) {
  TempDir dir;
  const Bytes rgb = random_rgb(4, 4, 1);
  EXPECT_THROW(write_image(dir.file("a.bmp"), 4, 4, rgb), std::invalid_argument);
  EXPECT_THROW(write_image(dir.file("png"), 4, 4, rgb), std::invalid_argument);
  EXPECT_FALSE(std::filesystem::exists(dir.file("a.bmp")));
  EXPECT_THROW(write_png(dir.file("a.png"), 5, 4, rgb), std::invalid_argument) << "buffer smaller than 5×4×3";
  EXPECT_THROW((void)encode_jpeg(4, 3, rgb, 90), std::invalid_argument);
  EXPECT_THROW((void)encode_jpeg(4, 4, rgb, 0), std::invalid_argument);
  EXPECT_THROW((void)encode_jpeg(4, 4, rgb, 101), std::invalid_argument);
  EXPECT_TRUE(is_image_path("a.png"));
  EXPECT_TRUE(is_image_path("dir.x/a.jpg"));
  EXPECT_TRUE(is_image_path("a.jpeg"));
  EXPECT_FALSE(is_image_path("a.png.gz"));
  EXPECT_FALSE(is_image_path("png"));
  EXPECT_FALSE(is_image_path(""));
  EXPECT_TRUE(has_suffix("depth.npy", ".npy"));
  EXPECT_FALSE(has_suffix("npy", ".npy"));
}

}  // namespace
}  // namespace iso
