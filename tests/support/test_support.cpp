#include "support/test_support.h"

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>
#include <stdexcept>

namespace iso::test {

FrameRequest sphere32_view(int w, int h) {
  FrameRequest r;
  r.isos = {IsoSurface{100.0}};
  r.camera.eye = {60, -40, 30};
  r.camera.target = {15.5, 15.5, 15.5};
  r.camera.width = w;
  r.camera.height = h;
  r.want_depth = true;
  r.want_normals = true;
  return r;
}

std::shared_ptr<const RenderTree> build_tree(const Volume& v, int degree, int levels, SplineMode mode) {
  BuildOptions opt;
  opt.degree = degree;
  opt.levels = levels;
  opt.mode = mode;
  return RenderTree::build(v, opt);
}

Volume random_volume(std::array<int, 3> dims, unsigned seed) {
  Volume v;
  v.dims = dims;
  v.samples.resize(v.voxel_count());
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(0.0f, 100.0f);
  for (auto& s : v.samples) s = u(rng);
  return v;
}

std::string shared_path(const std::string& relative) {
  const char* env = std::getenv("ISO_SHARED_DIR");
  std::string base = env && *env ? env : ISO_SHARED_DIR;
  return base + "/" + relative;
}

bool shared_available() {
  return std::filesystem::exists(shared_path("data")) && std::filesystem::exists(shared_path("golden"));
}

NpyArray read_npy(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error("cannot open " + path);
  char magic[6];
  in.read(magic, 6);
  if (std::memcmp(magic, "\x93NUMPY", 6) != 0) throw std::runtime_error(path + ": not a .npy file");
  unsigned char ver[2];
  in.read(reinterpret_cast<char*>(ver), 2);
  std::uint32_t header_len = 0;
  if (ver[0] == 1) {
    unsigned char l[2];
    in.read(reinterpret_cast<char*>(l), 2);
    header_len = l[0] | (l[1] << 8);
  } else {
    unsigned char l[4];
    in.read(reinterpret_cast<char*>(l), 4);
    header_len = l[0] | (l[1] << 8) | (l[2] << 16) | (static_cast<std::uint32_t>(l[3]) << 24);
  }
  std::string header(header_len, '\0');
  in.read(header.data(), header_len);
  auto descr_pos = header.find("'descr':");
  auto q1 = header.find('\'', descr_pos + 8);
  auto q2 = header.find('\'', q1 + 1);
  std::string descr = header.substr(q1 + 1, q2 - q1 - 1);
  if (header.find("'fortran_order': True") != std::string::npos) throw std::runtime_error(path + ": Fortran order");
  auto sp = header.find("'shape':");
  auto p1 = header.find('(', sp);
  auto p2 = header.find(')', p1);
  NpyArray out;
  std::string dims = header.substr(p1 + 1, p2 - p1 - 1);
  std::size_t count = 1;
  for (std::size_t pos = 0; pos < dims.size();) {
    while (pos < dims.size() && (dims[pos] == ' ' || dims[pos] == ',')) ++pos;
    if (pos >= dims.size()) break;
    std::size_t end = pos;
    while (end < dims.size() && dims[end] >= '0' && dims[end] <= '9') ++end;
    out.shape.push_back(std::stoul(dims.substr(pos, end - pos)));
    count *= out.shape.back();
    pos = end;
  }
  out.values.resize(count);
  if (descr == "<f8") {
    in.read(reinterpret_cast<char*>(out.values.data()), static_cast<std::streamsize>(count * 8));
  } else if (descr == "<f4") {
    std::vector<float> f(count);
    in.read(reinterpret_cast<char*>(f.data()), static_cast<std::streamsize>(count * 4));
    for (std::size_t i = 0; i < count; ++i) out.values[i] = f[i];
  } else if (descr == "|b1" || descr == "|u1") {
    std::vector<unsigned char> b(count);
    in.read(reinterpret_cast<char*>(b.data()), static_cast<std::streamsize>(count));
    for (std::size_t i = 0; i < count; ++i) out.values[i] = b[i];
  } else {
    throw std::runtime_error(path + ": unsupported dtype " + descr);
  }
  if (!in) throw std::runtime_error(path + ": truncated");
  return out;
}

}  // namespace iso::test
