// Uploads: POST /api/datasets?name=NAME with a NRRD, NIfTI or zipped DICOM series as the raw body (--allow-upload,
// its own bearer token). The Beast layer streams the body to a temporary file under --data-dir (never into
// memory); here the header is checked before any byte of the body is read, and the whole file is recognised by
// its magic bytes, loaded on the upload worker, moved into place and registered. No Beast here.
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <random>

#include "iso/server/service.h"
#include "iso/volume.h"
#include "logging.h"
#include "service_detail.h"

namespace iso::server {
using namespace detail;
namespace {

bool starts_with(std::string_view s, std::string_view prefix) { return s.substr(0, prefix.size()) == prefix; }

std::uint32_t u32(std::string_view b, std::size_t at, bool big) {
  const auto byte = [&](std::size_t i) { return static_cast<std::uint32_t>(static_cast<unsigned char>(b[at + i])); };
  return big ? (byte(0) << 24) | (byte(1) << 16) | (byte(2) << 8) | byte(3)
             : byte(0) | (byte(1) << 8) | (byte(2) << 16) | (byte(3) << 24);
}

/// An NRRD header's line naming a detached data file ("data file: x.raw", "datafile: LIST"): an upload must carry
/// its samples, and a header naming a file would make the server read one of its own files.
bool names_a_data_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string line;
  for (int n = 0; n < 4096 && std::getline(in, line); ++n) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (line.empty()) return false;  // the header ends at the first blank line
    std::string key = line.substr(0, line.find(':'));
    std::string lower;
    for (char c : key)
      if (c != ' ') lower += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
    if (lower == "datafile") return true;
  }
  return false;
}

std::string random_hex() {
  std::random_device rd;
  char buf[17];
  std::snprintf(buf, sizeof(buf), "%08x%08x", rd(), rd());
  return buf;
}

}  // namespace

std::string upload_format(std::string_view head) {
  if (head.size() >= 2 && static_cast<unsigned char>(head[0]) == 0x1f && static_cast<unsigned char>(head[1]) == 0x8b)
    return ".nii.gz";
  if (starts_with(head, "NRRD")) return ".nrrd";
  if (starts_with(head, std::string_view("PK\x03\x04", 4))) return ".zip";
  // NIfTI-1, one file: sizeof_hdr 348 in either byte order, magic "n+1\0" at 344 ("ni1" needs a second file).
  if (head.size() >= 348 && (u32(head, 0, false) == 348 || u32(head, 0, true) == 348) &&
      head.substr(344, 4) == std::string_view("n+1\0", 4))
    return ".nii";
  return {};
}

Upload::Upload(Service& service, std::string name, std::string client, std::string temp_path, std::size_t max_bytes)
    : service_(service), name_(std::move(name)), client_(std::move(client)), temp_path_(std::move(temp_path)),
      max_bytes_(max_bytes) {}

Upload::~Upload() {
  std::error_code ec;
  std::filesystem::remove(temp_path_, ec);
  for (const auto& f : more_files_) std::filesystem::remove(f, ec);
  if (!counted_) service_.metrics_.upload(false);
  service_.give_client_slot(client_);
  std::lock_guard<std::mutex> lock(service_.uploads_mutex_);
  service_.upload_names_.erase(name_);
  --service_.uploads_active_;
}

std::size_t Upload::min_rate() const { return service_.config_.min_upload_rate; }

void Upload::finish(bool accepted) {
  if (counted_) return;
  counted_ = true;
  service_.metrics_.upload(accepted);
}

bool Service::is_upload(std::string_view method, std::string_view target) {
  return method == "POST" && target_path(target) == "/api/datasets";
}

std::variant<HttpResponse, UploadPtr> Service::begin_upload(const HttpRequest& r, std::optional<std::uint64_t> length) {
  const std::string path = target_path(r.target);
  auto refuse = [&](HttpResponse resp) -> std::variant<HttpResponse, UploadPtr> {
    metrics_.upload(false);
    annotate(resp, r.method, path, client_of(r));
    return resp;
  };
  if (auto refusal = check_host(r)) return refuse(std::move(*refusal));
  if (auto refusal = check_origin(r)) return refuse(std::move(*refusal));
  if (!config_.allow_upload) {
    metrics_.error("forbidden");
    return refuse(error_response(proto::ErrorCode::forbidden, "uploads are off (start the server with --allow-upload)"));
  }
  // The upload token as a bearer only (a query string lands in access logs); its own throttle.
  const std::string client = client_of(r);
  const std::string key = throttle_key(client);
  if (const int wait_s = upload_throttle_.blocked_for(key); wait_s > 0) {
    metrics_.error("busy");
    return refuse(throttled_response("upload tokens", wait_s));
  }
  const TokenSeen seen = bearer_seen(r, config_.upload_token);
  if (seen != TokenSeen::right) {
    if (seen == TokenSeen::wrong) upload_throttle_.failed(key);
    metrics_.error("unauthorized");
    return refuse(error_response(proto::ErrorCode::unauthorized,
                                 seen == TokenSeen::wrong ? "the upload token is wrong (--upload-token-file of the server)"
                                                          : "POST /api/datasets needs the upload token "
                                                            "(--upload-token-file) as Authorization: Bearer"));
  }
  if (auto refusal = draining_refusal()) return refuse(std::move(*refusal));
  const auto name = query_param(r.target, "name");
  if (!name || !valid_dataset_name(*name) || !proto::is_valid_dataset_name(*name)) {
    metrics_.error("bad_request");
    return refuse(error_response(proto::ErrorCode::bad_request,
                                 name ? "the name '" + name->substr(0, 100) +
                                            "' is not a dataset name: 1-64 characters of A-Z a-z 0-9 _ - . (no leading "
                                            "'.', no '..')"
                                      : "name the dataset: POST /api/datasets?name=NAME",
                                 "name"));
  }
  auto taken = [&] {
    metrics_.error("conflict");
    return refuse(error_response(proto::ErrorCode::conflict, "a dataset named '" + *name + "' exists already", "name"));
  };
  if (registry_->contains(*name)) return taken();
  std::error_code ec;
  for (const char* ext : {".nrrd", ".nii", ".nii.gz", ".zip"})
    if (std::filesystem::exists(config_.data_dir + "/" + *name + ext, ec)) return taken();
  if (length && *length > config_.max_upload_bytes) {
    metrics_.error("too_large");
    return refuse(error_response(proto::ErrorCode::too_large, "the upload is " + std::to_string(*length) +
                                                                  " bytes, over the server's --max-upload-bytes (" +
                                                                  std::to_string(config_.max_upload_bytes) + ")"));
  }
  std::string temp;
  {
    std::unique_lock<std::mutex> lock(uploads_mutex_);
    if (upload_names_.count(*name)) {
      lock.unlock();
      return taken();
    }
    if (uploads_active_ >= config_.max_uploads) {
      lock.unlock();
      metrics_.error("busy");
      HttpResponse resp = json_response(503, proto::http_error_json(proto::ErrorCode::busy,
                                                                     "the server takes " + std::to_string(config_.max_uploads) +
                                                                         " uploads at once (--max-uploads); retry later"));
      resp.headers.emplace_back("Retry-After", "5");
      return refuse(std::move(resp));
    }
    if (!take_client_slot(key)) {
      lock.unlock();
      metrics_.error("busy");
      return refuse(client_limit_refusal("wait for one to end"));
    }
    upload_names_.insert(*name);
    ++uploads_active_;
    temp = config_.data_dir + "/.upload-" + std::to_string(++upload_serial_) + "-" + random_hex() + ".part";
  }
  log::http()->info("upload started: '{}' from {} ({})", *name, client,
                    length ? std::to_string(*length) + " bytes" : std::string("no Content-Length"));
  return std::make_shared<Upload>(*this, *name, key, temp, config_.max_upload_bytes);
}

HttpResponse Service::upload_refused(const UploadPtr& upload, int status, proto::ErrorCode code, const std::string& message) {
  upload->finish(false);
  metrics_.error(proto::to_string(code));
  HttpResponse resp = json_response(status, proto::http_error_json(code, message));
  annotate(resp, "POST", "/api/datasets", upload->client_);
  return resp;
}

void Service::finish_upload(UploadPtr upload, Respond respond) {
  std::function<void()> job = [this, upload = std::move(upload), respond = std::move(respond)]() mutable {
    HttpResponse resp = load_upload(*upload);
    annotate(resp, "POST", "/api/datasets", upload->client_);
    // Its files gone and its slots given back before the client hears: it may send the next one at once.
    upload.reset();
    respond(std::move(resp));
  };
  {
    std::lock_guard<std::mutex> lock(uploads_mutex_);
    if (!upload_stop_) {
      upload_jobs_.push_back(std::move(job));
      upload_cv_.notify_all();
      return;
    }
  }
  // The server is stopping: the ticket (destroyed with the job, outside the lock) removes the file.
}

void Service::upload_worker_loop() {
  for (;;) {
    std::function<void()> job;
    {
      std::unique_lock<std::mutex> lock(uploads_mutex_);
      upload_cv_.wait(lock, [&] { return upload_stop_ || !upload_jobs_.empty(); });
      if (upload_stop_) return;
      job = std::move(upload_jobs_.front());
      upload_jobs_.pop_front();
    }
    try {
      job();  // the job's ticket goes with it, and its files
    } catch (const std::exception& e) {
      log::http()->error("upload job failed: {}", e.what());
    }
  }
}

HttpResponse Service::load_upload(Upload& u) {
  namespace fs = std::filesystem;
  auto refuse = [&](int status, proto::ErrorCode code, const std::string& message) {
    u.finish(false);
    metrics_.error(proto::to_string(code));
    log::http()->info("upload refused: '{}': {}", u.name(), message);
    return json_response(status, proto::http_error_json(code, message));
  };
  std::string head(352, '\0');
  {
    std::ifstream in(u.temp_path(), std::ios::binary);
    in.read(head.data(), static_cast<std::streamsize>(head.size()));
    head.resize(static_cast<std::size_t>(std::max<std::streamsize>(0, in.gcount())));
  }
  if (head.empty()) return refuse(400, proto::ErrorCode::bad_request, "the upload is empty");
  const std::string ext = upload_format(head);
  if (ext.empty())
    return refuse(400, proto::ErrorCode::bad_request,
                  "the upload is not a volume: send a NRRD (attached data), a NIfTI-1 file (.nii or .nii.gz) or a "
                  "zipped DICOM series");
  if (ext == ".nrrd" && names_a_data_file(u.temp_path()))
    return refuse(400, proto::ErrorCode::bad_request,
                  "the NRRD header names a detached data file: upload a NRRD with its data attached");
  // The readers choose by extension: the body gets its format's before it is read.
  std::string loading = u.temp_path();
  loading.replace(loading.size() - 5, 5, ext);
  std::error_code ec;
  fs::rename(u.temp_path(), loading, ec);
  if (ec) return refuse(500, proto::ErrorCode::internal, "the upload could not be stored: " + ec.message());
  u.more_files_.push_back(loading);
  const std::string shown = u.name() + ext;  // what messages call the file
  auto message_of = [&](std::string text) {
    text = without_path(std::move(text), loading);
    const std::string tmp_name = fs::path(loading).filename().string();
    for (auto at = text.find(tmp_name); at != std::string::npos; at = text.find(tmp_name, at + shown.size()))
      text.replace(at, tmp_name.size(), shown);
    return text;
  };
  std::shared_ptr<const Volume> volume;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    // Inflating (a .nii.gz, a zipped series) stops at the memory budget: a small upload must not claim more.
    LoadOptions options;
    options.max_bytes = registry_->memory_budget();
    options.isolate = true;  // a hostile zipped series must not take GDCM, and the server with it, down
    options.allow_data_file = false;  // enforced by the loader: names_a_data_file above only reads 4096 lines
    volume = std::make_shared<const Volume>(load_volume(loading, options));
  } catch (const std::bad_alloc&) {
    return refuse(413, proto::ErrorCode::too_large, "the uploaded volume does not fit in the server's memory");
  } catch (const std::exception& e) {
    return refuse(400, proto::ErrorCode::bad_request, "the upload is not a usable volume: " + message_of(e.what()));
  }
  const std::size_t bytes = volume->voxel_count() * sizeof(float);
  if (bytes > registry_->memory_budget())
    return refuse(413, proto::ErrorCode::too_large,
                  "the uploaded volume takes " + std::to_string(bytes >> 20) + " MiB as float32, over the server's "
                  "--memory-budget (" + std::to_string(registry_->memory_budget() >> 20) + " MiB)");
  // Into place without overwriting anything: link fails if the name exists, whoever made it.
  const std::string final_path = config_.data_dir + "/" + u.name() + ext;
  if (::link(loading.c_str(), final_path.c_str()) != 0) {
    if (errno == EEXIST)
      return refuse(409, proto::ErrorCode::conflict, "a dataset named '" + u.name() + "' exists already");
    return refuse(500, proto::ErrorCode::internal, std::string("the upload could not be stored: ") + std::strerror(errno));
  }
  DatasetSpec spec;
  spec.name = u.name();
  spec.path = final_path;
  if (!registry_->add(spec, volume)) {
    fs::remove(final_path, ec);
    return refuse(409, proto::ErrorCode::conflict, "a dataset named '" + u.name() + "' exists already");
  }
  u.finish(true);
  for (const auto& w : volume->warnings) log::http()->warn("upload '{}': {}", u.name(), message_of(w));
  log::http()->info("upload accepted: '{}' ({}) {}x{}x{} in {:.0f} ms", u.name(), shown, volume->dims[0],
                    volume->dims[1], volume->dims[2],
                    std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count());
  const auto summary = registry_->summary(u.name());
  return json_response(201, proto::dataset_json(to_info(*summary)));
}

}  // namespace iso::server
