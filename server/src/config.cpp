// Parsing what `isowave serve` is told: dataset specs, byte sizes, the JSON config file, a data folder.
#include "iso/server/config.h"

#include "iso/dicom.h"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace iso::server {
namespace {

std::array<double, 3> parse_triple(const std::string& text, const std::string& what) {
  std::array<double, 3> v{};
  std::stringstream ss(text);
  std::string part;
  int n = 0;
  while (std::getline(ss, part, ',')) {
    if (n >= 3) break;
    try {
      std::size_t used = 0;
      v[static_cast<std::size_t>(n)] = std::stod(part, &used);
      if (used != part.size()) throw std::invalid_argument(part);
    } catch (const std::exception&) {
      throw std::invalid_argument(what + ": '" + part + "' is not a number");
    }
    ++n;
  }
  if (n != 3 || std::count(text.begin(), text.end(), ',') != 2)
    throw std::invalid_argument(what + ": expected three comma-separated numbers, got '" + text + "'");
  return v;
}

int parse_int(const std::string& text, const std::string& what) {
  try {
    std::size_t used = 0;
    const int v = std::stoi(text, &used);
    if (used != text.size()) throw std::invalid_argument(text);
    return v;
  } catch (const std::exception&) {
    throw std::invalid_argument(what + ": '" + text + "' is not an integer");
  }
}

bool valid_name(const std::string& n) { return valid_dataset_name(n); }

void apply_option(DatasetSpec& spec, const std::string& key, const std::string& value) {
  const std::string what = "dataset '" + spec.name + "' option " + key;
  if (key == "spacing") {
    spec.load.spacing = parse_triple(value, what);
  } else if (key == "dims") {
    auto d = parse_triple(value, what);
    std::array<int, 3> di{};
    for (std::size_t i = 0; i < 3; ++i) {
      if (d[i] < 1 || d[i] != std::floor(d[i])) throw std::invalid_argument(what + ": dims must be positive integers");
      di[i] = static_cast<int>(d[i]);
    }
    spec.load.dims = di;
  } else if (key == "dtype") {
    spec.load.dtype = parse_sample_type(value);
  } else if (key == "endian") {
    if (value != "little" && value != "big") throw std::invalid_argument(what + ": use little or big");
    spec.load.endian = value == "big" ? Endian::big : Endian::little;
  } else if (key == "downsample") {
    spec.downsample = parse_int(value, what);
    if (spec.downsample < 1 || spec.downsample > 16) throw std::invalid_argument(what + ": must be in 1..16");
  } else if (key == "mode") {
    spec.mode = parse_spline_mode(value);
  } else if (key == "levels") {
    spec.levels = parse_int(value, what);
  } else if (key == "cell_ranges") {
    if (value != "on" && value != "off") throw std::invalid_argument(what + ": use on or off");
    spec.cell_ranges = value == "on";
  } else if (key == "coef_bits") {
    spec.coef_bits = parse_int(value, what);
    if (spec.coef_bits != 32 && spec.coef_bits != 16 && spec.coef_bits != 8)
      throw std::invalid_argument(what + ": use 32, 16 or 8");
  } else if (key == "preload") {
    std::stringstream ss(value);
    std::string part;
    spec.preload_degrees.clear();
    while (std::getline(ss, part, ',')) {
      const int d = parse_int(part, what);
      if (d < 1 || d > 3) throw std::invalid_argument(what + ": degrees are 1, 2 or 3");
      spec.preload_degrees.push_back(d);
    }
  } else if (key == "series") {
    // A SeriesInstanceUID (digits and dots, at most 64) or N, the N-th series (1-based) of the source.
    const bool ok = !value.empty() && value.size() <= 64 &&
                    std::all_of(value.begin(), value.end(), [](unsigned char c) { return std::isdigit(c) || c == '.'; });
    if (!ok) throw std::invalid_argument(what + ": use a series number N (1, 2, ...) or a SeriesInstanceUID");
    if (value.find('.') == std::string::npos && parse_int(value, what) < 1)
      throw std::invalid_argument(what + ": series numbers start at 1");
    spec.load.series = value;
  } else {
    throw std::invalid_argument("dataset '" + spec.name + "': unknown option '" + key +
                                "' (use spacing, dims, dtype, endian, downsample, mode, levels, cell_ranges, coef_bits, preload, "
                                "series)");
  }
}

/// `text` as a dataset name: characters outside [A-Za-z0-9_.-] become '_', at most `limit` characters, no
/// leading '.'.
std::string sanitized_name(std::string name, std::size_t limit = 64) {
  for (auto& ch : name)
    if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '_' || ch == '-' || ch == '.')) ch = '_';
  if (name.size() > limit) name.resize(limit);
  if (!name.empty() && name[0] == '.') name[0] = '_';
  return name;
}

bool ends_with(const std::string& s, const std::string& suffix) {
  return s.size() > suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

const char* const kVolumeSuffixes[] = {".raw.gz", ".raw", ".nrrd", ".nhdr", ".nii.gz", ".nii"};

/// The datasets of one DICOM source: one per series (see scan_data_dir).
std::vector<DatasetSpec> dicom_specs(const std::string& path, const std::string& base) {
  const auto series = list_dicom_series_isolated(path);
  std::vector<DatasetSpec> out;
  if (series.empty()) return out;
  if (series.size() == 1) {
    DatasetSpec spec;
    spec.name = base;
    spec.path = path;
    spec.load.series = series[0].uid;
    out.push_back(std::move(spec));
    return out;
  }
  // SeriesNumber when every series has its own, else the position (1-based, the order series=N counts).
  std::vector<int> numbers;
  for (const auto& s : series) numbers.push_back(s.number);
  std::vector<int> sorted = numbers;
  std::sort(sorted.begin(), sorted.end());
  const bool use_numbers =
      !sorted.empty() && sorted.front() >= 0 && std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end();
  for (std::size_t i = 0; i < series.size(); ++i) {
    DatasetSpec spec;
    const std::string n = std::to_string(use_numbers ? numbers[i] : static_cast<int>(i + 1));
    spec.name = base.substr(0, 63 - n.size()) + "-" + n;
    spec.path = path;
    spec.load.series = series[i].uid;
    out.push_back(std::move(spec));
  }
  return out;
}

}  // namespace

bool valid_dataset_name(const std::string& n) {
  if (n.empty() || n.size() > 64 || n[0] == '.') return false;
  return std::all_of(n.begin(), n.end(), [](unsigned char c) { return std::isalnum(c) || c == '_' || c == '-' || c == '.'; });
}

DatasetSpec parse_dataset_spec(const std::string& text) {
  const auto eq = text.find('=');
  if (eq == std::string::npos || eq == 0)
    throw std::invalid_argument("--dataset '" + text + "': expected name=path[,option=value...]");
  DatasetSpec spec;
  spec.name = text.substr(0, eq);
  if (!valid_name(spec.name))
    throw std::invalid_argument("--dataset: name '" + spec.name + "' must be 1-64 characters of A-Z a-z 0-9 _ - .");
  // Split on commas; a piece without '=' continues the previous value (spacing=1,1,2).
  std::vector<std::string> pieces;
  std::stringstream ss(text.substr(eq + 1));
  std::string piece;
  while (std::getline(ss, piece, ',')) pieces.push_back(piece);
  if (pieces.empty() || pieces[0].empty()) throw std::invalid_argument("--dataset '" + text + "': no path");
  spec.path = pieces[0];
  std::string key, value;
  for (std::size_t i = 1; i < pieces.size(); ++i) {
    const auto e = pieces[i].find('=');
    if (e == std::string::npos) {
      if (key.empty()) throw std::invalid_argument("--dataset '" + text + "': '" + pieces[i] + "' is not key=value");
      value += "," + pieces[i];
      continue;
    }
    if (!key.empty()) apply_option(spec, key, value);
    key = pieces[i].substr(0, e);
    value = pieces[i].substr(e + 1);
  }
  if (!key.empty()) apply_option(spec, key, value);
  return spec;
}

std::size_t parse_byte_size(const std::string& text) {
  std::size_t used = 0;
  double v = 0;
  try {
    v = std::stod(text, &used);
  } catch (const std::exception&) {
    throw std::invalid_argument("'" + text + "' is not a size (e.g. 8GiB, 512MiB)");
  }
  std::string unit = text.substr(used);
  for (auto& c : unit) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  double mult = 1;
  if (unit.empty() || unit == "b") mult = 1;
  else if (unit == "k" || unit == "kib" || unit == "kb") mult = 1024.0;
  else if (unit == "m" || unit == "mib" || unit == "mb") mult = 1024.0 * 1024;
  else if (unit == "g" || unit == "gib" || unit == "gb") mult = 1024.0 * 1024 * 1024;
  else if (unit == "t" || unit == "tib" || unit == "tb") mult = 1024.0 * 1024 * 1024 * 1024;
  else throw std::invalid_argument("'" + text + "': unknown unit '" + unit + "' (use B, KiB, MiB, GiB, TiB)");
  if (!(v >= 0) || !std::isfinite(v * mult)) throw std::invalid_argument("'" + text + "' is not a size");
  return static_cast<std::size_t>(v * mult);
}

std::size_t parse_gpu_budget(const std::string& text) {
  if (text == "auto") return 0;
  const std::size_t bytes = parse_byte_size(text);
  if (bytes < (std::size_t(1) << 20))
    throw std::invalid_argument("GPU memory budget '" + text + "' is below 1 MiB (use auto for the default)");
  return bytes;
}

void load_config_file(const std::string& path, ServerConfig& c) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("config file '" + path + "' cannot be read");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(in);
  } catch (const std::exception& e) {
    throw std::invalid_argument("config file '" + path + "': " + e.what());
  }
  if (!j.is_object()) throw std::invalid_argument("config file '" + path + "': expected a JSON object");
  for (auto it = j.begin(); it != j.end(); ++it) {
    const std::string& k = it.key();
    const auto& v = it.value();
    try {
      if (k == "listen") {
        const std::string s = v.get<std::string>();
        const auto colon = s.rfind(':');
        if (colon == std::string::npos) throw std::invalid_argument("expected host:port");
        c.listen_host = s.substr(0, colon);
        c.listen_port = std::stoi(s.substr(colon + 1));
      } else if (k == "datasets") {
        for (const auto& d : v) {
          std::string spec = d.at("name").get<std::string>() + "=" + d.at("path").get<std::string>();
          for (auto o = d.begin(); o != d.end(); ++o) {
            if (o.key() == "name" || o.key() == "path") continue;
            std::string val;
            if (o.value().is_array()) {
              for (std::size_t i = 0; i < o.value().size(); ++i)
                val += (i ? "," : "") + (o.value()[i].is_string() ? o.value()[i].get<std::string>() : o.value()[i].dump());
            } else {
              val = o.value().is_string() ? o.value().get<std::string>() : o.value().dump();
            }
            spec += "," + o.key() + "=" + val;
          }
          c.datasets.push_back(parse_dataset_spec(spec));
        }
      } else if (k == "data_dir") c.data_dir = v.get<std::string>();
      else if (k == "token") c.token = v.get<std::string>();
      else if (k == "token_file") c.token = read_token_file(v.get<std::string>());
      else if (k == "admin_token") c.admin_token = v.get<std::string>();
      else if (k == "admin_token_file") c.admin_token = read_token_file(v.get<std::string>());
      else if (k == "instance") c.instance = v.get<std::string>();
      else if (k == "drain_timeout") c.drain_timeout_s = v.get<double>();
      else if (k == "port_file") c.port_file = v.get<std::string>();
      else if (k == "io_threads") c.io_threads = v.get<int>();
      else if (k == "encoder_threads") c.encoder_threads = v.get<int>();
      else if (k == "backend") c.backend = v.get<std::string>();
      else if (k == "threads") c.threads = v.get<int>();
      else if (k == "memory_budget") c.memory_budget = v.is_string() ? parse_byte_size(v.get<std::string>()) : v.get<std::size_t>();
      else if (k == "gpu_memory_budget")
        c.gpu_memory_budget = v.is_string() ? parse_gpu_budget(v.get<std::string>()) : v.get<std::size_t>();
      else if (k == "max_sessions") c.max_sessions = v.get<int>();
      else if (k == "max_connections") c.max_connections = v.get<int>();
      else if (k == "failure_backoff") c.failure_backoff_s = v.get<double>();
      else if (k == "max_sessions_per_client") c.max_sessions_per_client = v.get<int>();
      else if (k == "slice_ms") c.slice_ms = v.get<int>();
      else if (k == "log_level") c.log_level = v.get<std::string>();
      else if (k == "web_root") c.web_root = v.get<std::string>();
      else if (k == "allow_origin") c.allow_origins = v.get<std::vector<std::string>>();
      else if (k == "allow_host") c.allow_hosts = v.get<std::vector<std::string>>();
      else if (k == "trusted_proxy") c.trusted_proxies = v.get<std::vector<std::string>>();
      else if (k == "max_message_bytes") c.max_message_bytes = v.get<std::size_t>();
      else if (k == "max_body_bytes") c.max_body_bytes = v.get<std::size_t>();
      else if (k == "max_request_rate") c.max_request_rate = v.get<double>();
      else if (k == "idle_timeout") c.idle_timeout_s = v.get<int>();
      else if (k == "request_timeout") c.request_timeout_s = v.get<int>();
      else if (k == "max_auth_failures") c.max_auth_failures = v.get<int>();
      else if (k == "private_static") c.private_static = v.get<bool>();
      else if (k == "frame_budget_ms") c.interactive_budget_ms = v.get<int>();
      else if (k == "still_delay_ms") c.still_delay_ms = v.get<int>();
      else if (k == "interactive_quality") c.interactive_jpeg_quality = v.get<int>();
      else if (k == "pace_detail") c.pace_detail = v.get<bool>();
      else if (k == "max_frame_cost") c.max_frame_cost = v.get<double>();
      else if (k == "max_frame_ms") c.max_frame_ms = v.get<int>();
      else if (k == "hide_descriptions") c.hide_descriptions = v.get<bool>();
      else if (k == "allow_upload") c.allow_upload = v.get<bool>();
      else if (k == "upload_token_file") c.upload_token = read_token_file(v.get<std::string>());
      else if (k == "max_upload_bytes")
        c.max_upload_bytes = v.is_string() ? parse_byte_size(v.get<std::string>()) : v.get<std::size_t>();
      else if (k == "max_uploads") c.max_uploads = v.get<int>();
      else if (k == "min_upload_rate")
        c.min_upload_rate = v.is_string() ? parse_byte_size(v.get<std::string>()) : v.get<std::size_t>();
      else throw std::invalid_argument("unknown key");
    } catch (const std::exception& e) {
      throw std::invalid_argument("config file '" + path + "', key '" + k + "': " + e.what());
    }
  }
}

std::string read_token_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument("cannot read the token file '" + path + "'");
  std::string token;
  std::getline(in, token);
  while (!token.empty() && (token.back() == '\r' || token.back() == ' ')) token.pop_back();
  if (token.empty()) throw std::invalid_argument("the token file '" + path + "' holds no token");
  return token;
}

std::vector<DatasetSpec> scan_data_dir(const std::string& dir, std::vector<std::string>* problems) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw std::invalid_argument("--data-dir '" + dir + "' is not a folder");
  std::vector<DatasetSpec> out;
  std::vector<fs::path> entries;
  for (const auto& entry : fs::directory_iterator(dir, ec)) entries.push_back(entry.path());
  std::sort(entries.begin(), entries.end());
  for (const auto& entry : entries) {
    const std::string file = entry.filename().string();
    if (file.empty() || file[0] == '.') continue;  // hidden, and uploads in progress
    const bool folder = fs::is_directory(entry, ec);
    if (!folder && !fs::is_regular_file(entry, ec)) continue;
    bool volume = false;
    for (const char* suffix : kVolumeSuffixes) {
      if (folder || !ends_with(file, suffix)) continue;
      DatasetSpec spec;
      spec.name = sanitized_name(file.substr(0, file.size() - std::string(suffix).size()));
      spec.path = entry.string();
      out.push_back(std::move(spec));
      volume = true;
      break;
    }
    if (volume || !is_dicom_source(entry.string())) continue;
    std::string base = file;
    for (const char* ext : {".zip", ".ZIP", ".dcm", ".DCM"})
      if (ends_with(base, ext)) base.resize(base.size() - 4);
    try {
      for (auto& spec : dicom_specs(entry.string(), sanitized_name(base, 56))) out.push_back(std::move(spec));
    } catch (const std::exception& e) {
      if (problems) problems->push_back(file + ": " + e.what());
    }
  }
  std::sort(out.begin(), out.end(), [](const DatasetSpec& a, const DatasetSpec& b) { return a.name < b.name; });
  return out;
}

std::optional<std::string> check_dataset(const DatasetSpec& spec) {
  namespace fs = std::filesystem;
  const std::string& path = spec.path;
  if (path.rfind("synth:", 0) == 0) return std::nullopt;
  std::error_code ec;
  const auto status = fs::status(path, ec);
  if (ec || !fs::exists(status)) return "'" + path + "' does not exist";
  if (fs::is_directory(status)) {
    fs::directory_iterator it(path, ec);
    if (ec) return "the folder '" + path + "' cannot be read: " + ec.message();
  } else {
    if (!fs::is_regular_file(status)) return "'" + path + "' is not a file or a folder";
    std::ifstream in(path, std::ios::binary);
    char byte;
    if (!in || !in.read(&byte, 1)) return "'" + path + "' cannot be read (permissions, or an empty file)";
  }
  bool known = false;
  for (const char* suffix : kVolumeSuffixes) known = known || ends_with(path, suffix);
  if (known) return std::nullopt;
  if (!is_dicom_source(path))
    return "'" + path + "': the format is not recognised (raw with dims in the name, .nrrd, .nhdr, .nii, "
           ".nii.gz, or DICOM: a folder, a .zip, a .dcm)";
  if (!dicom_supported()) return "'" + path + "' is DICOM, and this build reads no DICOM (built without GDCM)";
  std::vector<DicomSeriesInfo> series;
  try {
    series = list_dicom_series_isolated(path);
  } catch (const std::exception& e) {
    return std::string(e.what());
  }
  if (series.empty()) return "'" + path + "' holds no DICOM series";
  if (!spec.load.series) {
    if (series.size() == 1) return std::nullopt;
    std::string list;
    for (std::size_t i = 0; i < series.size() && i < 10; ++i)
      list += (i ? "; " : "") + std::to_string(i + 1) + ": number " + std::to_string(series[i].number) + ", " +
              std::to_string(series[i].usable) + " slices";
    return "'" + path + "' holds " + std::to_string(series.size()) + " series (" + list +
           "): choose one with series=N or series=UID";
  }
  const std::string& want = *spec.load.series;
  for (std::size_t i = 0; i < series.size(); ++i)
    if (series[i].uid == want || std::to_string(i + 1) == want) return std::nullopt;
  return "'" + path + "' has no series '" + want + "' (it holds " + std::to_string(series.size()) + ")";
}

DatasetSpec default_dataset() {
  DatasetSpec spec;
  const char* colin = "/usr/share/mricron/templates/ch2.nii.gz";
  std::error_code ec;
  if (std::filesystem::exists(colin, ec)) {
    spec.name = "head";
    spec.path = colin;
  } else {
    spec.name = "phantom";
    spec.path = "synth:shepp-logan:128";
  }
  spec.preload_degrees = {3};
  return spec;
}

}  // namespace iso::server
