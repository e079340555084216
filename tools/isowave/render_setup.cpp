#include "isowave/render_setup.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "isowave/cli_common.h"

namespace iso::cli {

IsoSurface parse_iso(const std::string& text) {
  IsoSurface s;
  std::vector<std::string> parts;
  std::stringstream ss(text);
  std::string part;
  while (std::getline(ss, part, ':')) parts.push_back(part);
  if (parts.empty() || parts.size() > 3) throw CLI::ValidationError("--iso", "expected V[:r,g,b[:opacity]], got '" + text + "'");
  try {
    std::size_t used = 0;
    s.value = std::stod(parts[0], &used);
    if (used != parts[0].size()) throw std::invalid_argument(parts[0]);
  } catch (const std::exception&) {
    throw CLI::ValidationError("--iso", "'" + parts[0] + "' is not an isovalue");
  }
  if (parts.size() >= 2) {
    auto c = parse_vec3(parts[1], "--iso colour");
    for (double ch : c)
      if (ch < 0 || ch > 1) throw CLI::ValidationError("--iso", "colour components must be in [0,1]: '" + text + "'");
    s.color = c;
  }
  if (parts.size() == 3) {
    try {
      s.opacity = std::stod(parts[2]);
    } catch (const std::exception&) {
      throw CLI::ValidationError("--iso", "'" + parts[2] + "' is not an opacity");
    }
    if (!(s.opacity >= 0 && s.opacity <= 1)) throw CLI::ValidationError("--iso", "opacity must be in [0,1]: '" + text + "'");
  }
  return s;
}

Camera default_camera(const RenderTree& tree, int width, int height, double fovy_deg,
                      const std::optional<PatientOrientation>& orientation) {
  const auto d = tree.dims();
  const auto sp = tree.spacing();
  const Vec3<double> hi{(d[0] - 1) * sp[0], (d[1] - 1) * sp[1], (d[2] - 1) * sp[2]};
  Camera c;
  c.width = width;
  c.height = height;
  c.fovy_deg = fovy_deg;
  c.target = hi * 0.5;
  const double radius = 0.5 * length(hi);
  // Fit the bounding sphere in the narrower of the two fields of view.
  const double half_v = fovy_deg * 3.14159265358979323846 / 360.0;
  const double half_h = std::atan(std::tan(half_v) * width / height);
  const double dist = radius / std::sin(std::min(half_v, half_h)) * 1.02;
  // A three-quarter view from +y: the anterior side for RAS-ordered scans such as the NIfTI templates.
  c.eye = c.target + normalize(Vec3<double>{0.6, 1.0, 0.4}) * dist;
  c.up = Vec3<double>{0, 0, 1};
  if (orientation) {
    // Model coordinates follow the index axes; a patient direction p (LPS) is m[n] = axes[n]·p there.
    const auto& ax = orientation->axes;
    const Vec3<double> anterior{-ax[0][1], -ax[1][1], -ax[2][1]};  // LPS (0,-1,0)
    const Vec3<double> superior{ax[0][2], ax[1][2], ax[2][2]};    // LPS (0,0,1)
    c.eye = c.target + normalize(anterior) * dist;
    c.up = superior;
  }
  return c;
}

std::array<int, 2> parse_size(const std::string& text) {
  auto x = text.find('x');
  try {
    if (x == std::string::npos) throw std::invalid_argument(text);
    std::size_t u1 = 0, u2 = 0;
    int w = std::stoi(text.substr(0, x), &u1), h = std::stoi(text.substr(x + 1), &u2);
    if (u1 != x || u2 != text.size() - x - 1) throw std::invalid_argument(text);
    if (w < 1 || h < 1 || w > kMaxImageSide || h > kMaxImageSide) throw std::out_of_range(text);
    return {w, h};
  } catch (const std::exception&) {
    throw CLI::ValidationError("--size", "expected WxH with each side in 1.." + std::to_string(kMaxImageSide) + ", got '" + text + "'");
  }
}

TimeSummary summarize(std::vector<double> ms) {
  TimeSummary s;
  if (ms.empty()) return s;
  std::sort(ms.begin(), ms.end());
  const std::size_t n = ms.size();
  s.median = n % 2 ? ms[n / 2] : 0.5 * (ms[n / 2 - 1] + ms[n / 2]);
  s.min = ms.front();
  s.max = ms.back();
  return s;
}

}  // namespace iso::cli
