// Config parsing, static-file path rules, query parameters, token comparison and the .npy writer.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "iso/server/config.h"
#include "iso/server/dataset_registry.h"
#include "iso/server/service.h"
#include "iso/server/static_files.h"

namespace iso::server {
namespace {

namespace fs = std::filesystem;

TEST(Config, DatasetSpecWithSpacingCommasAndPreload) {
  const DatasetSpec s = parse_dataset_spec("foot=/data/foot_64x64x64_uint8.raw,spacing=0.5,0.75,1.25,preload=2,3");
  EXPECT_EQ(s.name, "foot");
  EXPECT_EQ(s.path, "/data/foot_64x64x64_uint8.raw");
  ASSERT_TRUE(s.load.spacing);
  EXPECT_EQ(*s.load.spacing, (std::array<double, 3>{0.5, 0.75, 1.25}));
  EXPECT_EQ(s.preload_degrees, (std::vector<int>{2, 3}));
  const DatasetSpec t = parse_dataset_spec("sphere=synth:sphere:48");
  EXPECT_EQ(t.path, "synth:sphere:48");
  EXPECT_FALSE(t.load.spacing);
  EXPECT_TRUE(t.cell_ranges);
  EXPECT_FALSE(parse_dataset_spec("sphere=synth:sphere:48,cell_ranges=off").cell_ranges);
  EXPECT_TRUE(parse_dataset_spec("sphere=synth:sphere:48,cell_ranges=on").cell_ranges);
  EXPECT_EQ(t.coef_bits, 32);
  EXPECT_EQ(parse_dataset_spec("sphere=synth:sphere:48,coef_bits=16").coef_bits, 16);
  EXPECT_EQ(parse_dataset_spec("sphere=synth:sphere:48,coef_bits=8").coef_bits, 8);
}

TEST(Config, DatasetSpecErrors) {
  EXPECT_THROW(parse_dataset_spec("foot=/x.raw,colour=red"), std::invalid_argument);
  try {
    parse_dataset_spec("foot=/x.raw,colour=red");
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("colour"), std::string::npos) << e.what();
  }
  EXPECT_THROW(parse_dataset_spec("../etc=/x.raw"), std::invalid_argument);
  EXPECT_THROW(parse_dataset_spec("a/b=/x.raw"), std::invalid_argument);
  EXPECT_THROW(parse_dataset_spec("=/x.raw"), std::invalid_argument);
  EXPECT_THROW(parse_dataset_spec("noequals"), std::invalid_argument);
  EXPECT_THROW(parse_dataset_spec("foot=/x.raw,spacing=1,2"), std::invalid_argument);
  EXPECT_THROW(parse_dataset_spec("foot=/x.raw,preload=4"), std::invalid_argument);
  EXPECT_THROW(parse_dataset_spec("foot=/x.raw,cell_ranges=maybe"), std::invalid_argument);
  EXPECT_THROW(parse_dataset_spec("foot=/x.raw,coef_bits=12"), std::invalid_argument);
  EXPECT_THROW(parse_dataset_spec("foot=/x.raw,coef_bits=sixteen"), std::invalid_argument);
}

TEST(Config, ByteSizes) {
  EXPECT_EQ(parse_byte_size("8GiB"), std::size_t(8) << 30);
  EXPECT_EQ(parse_byte_size("512MiB"), std::size_t(512) << 20);
  EXPECT_EQ(parse_byte_size("1000000"), 1000000u);
  const std::size_t g15 = parse_byte_size("1.5G");
  EXPECT_TRUE(g15 == 1500000000u || g15 == (std::size_t(3) << 29)) << g15;
  EXPECT_THROW(parse_byte_size("lots"), std::invalid_argument);
  EXPECT_THROW(parse_byte_size(""), std::invalid_argument);
  EXPECT_THROW(parse_byte_size("-5MiB"), std::invalid_argument);
}

TEST(Config, GpuBudgetIsAutoOrASizeOfAtLeastOneMebibyte) {
  EXPECT_EQ(parse_gpu_budget("auto"), 0u);
  EXPECT_EQ(parse_gpu_budget("12GiB"), std::size_t(12) << 30);
  EXPECT_THROW(parse_gpu_budget("0"), std::invalid_argument);  // not "no budget": auto says that
  EXPECT_THROW(parse_gpu_budget("100KiB"), std::invalid_argument);
  EXPECT_THROW(parse_gpu_budget("lots"), std::invalid_argument);
}

TEST(Config, ConfigFileWithABadKeyNamesFileAndKey) {
  char tmpl[] = "/tmp/isowave-cfg-XXXXXX";
  ASSERT_NE(mkdtemp(tmpl), nullptr);
  const std::string good = std::string(tmpl) + "/good.json", bad = std::string(tmpl) + "/bad.json";
  std::ofstream(good) << R"({"listen": "127.0.0.1:0", "token": "abc", "datasets": [{"name": "s", "path": "synth:sphere:16"}],
                            "request_timeout": 12, "max_auth_failures": 4, "private_static": true,
                            "gpu_memory_budget": "2GiB", "pace_detail": false})";
  std::ofstream(bad) << R"({"listen": "127.0.0.1:0", "no_such_key": 1})";
  ServerConfig c;
  ASSERT_NO_THROW(load_config_file(good, c));
  EXPECT_EQ(c.token, "abc");
  EXPECT_EQ(c.request_timeout_s, 12);
  EXPECT_EQ(c.max_auth_failures, 4);
  EXPECT_TRUE(c.private_static);
  EXPECT_FALSE(c.pace_detail);
  EXPECT_EQ(c.gpu_memory_budget, std::size_t(2) << 30);
  ASSERT_EQ(c.datasets.size(), 1u);
  EXPECT_EQ(c.datasets[0].name, "s");
  ServerConfig d;
  try {
    load_config_file(bad, d);
    ADD_FAILURE() << "a config file with an unknown key was accepted";
  } catch (const std::invalid_argument& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("no_such_key"), std::string::npos) << what;
    EXPECT_NE(what.find("bad.json"), std::string::npos) << what;
  }
  fs::remove_all(tmpl);
}

// Every flag has its key ('-' as '_'): the four below were refused as unknown keys before.
TEST(Config, ConfigFileTakesTheFileAndThreadKeysOfTheFlags) {
  const fs::path dir = fs::temp_directory_path() / ("iso-config-keys-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "token") << "s3cret  \n";
  const fs::path file = dir / "keys.json";
  std::ofstream(file) << R"({"token_file": ")" << (dir / "token").string()
                      << R"(", "port_file": "/run/iso/port", "io_threads": 3, "encoder_threads": 2})";
  ServerConfig c;
  ASSERT_NO_THROW(load_config_file(file.string(), c));
  EXPECT_EQ(c.token, "s3cret");
  EXPECT_EQ(c.port_file, "/run/iso/port");
  EXPECT_EQ(c.io_threads, 3);
  EXPECT_EQ(c.encoder_threads, 2);
  std::ofstream(file) << R"({"token_file": ")" << (dir / "missing").string() << R"("})";
  try {
    ServerConfig d;
    load_config_file(file.string(), d);
    ADD_FAILURE() << "a missing token file was accepted";
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("token_file"), std::string::npos) << e.what();
  }
  fs::remove_all(dir);
}

TEST(Config, DatasetSpecSeriesIsANumberOrAUid) {
  EXPECT_EQ(parse_dataset_spec("ct=/data/exam,series=2").load.series, std::optional<std::string>("2"));
  EXPECT_EQ(parse_dataset_spec("ct=/data/exam,series=1.2.840.113619.2.55,preload=3").load.series,
            std::optional<std::string>("1.2.840.113619.2.55"));
  EXPECT_FALSE(parse_dataset_spec("ct=/data/exam").load.series);
  for (const char* bad : {"ct=/x,series=", "ct=/x,series=0", "ct=/x,series=abc", "ct=/x,series=../1", "ct=/x,series=-1"})
    EXPECT_THROW(parse_dataset_spec(bad), std::invalid_argument) << bad;
}

TEST(Config, ConfigFileTakesTheUploadAndListingKeys) {
  const fs::path dir = fs::temp_directory_path() / ("iso-config-upload-" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "up") << "uptoken\n";
  const fs::path file = dir / "c.json";
  std::ofstream(file) << R"({"allow_upload": true, "upload_token_file": ")" << (dir / "up").string()
                      << R"(", "max_upload_bytes": "2MiB", "max_uploads": 3, "min_upload_rate": "64KiB",
                           "hide_descriptions": true, "datasets": [{"name": "ct", "path": "/x", "series": 2}]})";
  ServerConfig c;
  ASSERT_NO_THROW(load_config_file(file.string(), c));
  EXPECT_TRUE(c.allow_upload);
  EXPECT_EQ(c.upload_token, "uptoken");
  EXPECT_EQ(c.max_upload_bytes, std::size_t(2) << 20);
  EXPECT_EQ(c.max_uploads, 3);
  EXPECT_EQ(c.min_upload_rate, std::size_t(64) << 10);
  EXPECT_TRUE(c.hide_descriptions);
  ASSERT_EQ(c.datasets.size(), 1u);
  EXPECT_EQ(c.datasets[0].load.series, std::optional<std::string>("2"));
  ServerConfig d;
  EXPECT_FALSE(d.allow_upload) << "uploads are off by default";
  EXPECT_EQ(d.max_upload_bytes, std::size_t(1) << 30);
  fs::remove_all(dir);
}

TEST(Config, CheckDatasetNamesWhatIsWrongWithoutLoading) {
  const fs::path dir = fs::temp_directory_path() / ("iso-check-" + std::to_string(::getpid()));
  fs::create_directories(dir / "empty_folder");
  std::ofstream(dir / "table.csv") << "1,2\n";
  std::ofstream(dir / "head.nii.gz") << "x";
  auto why = [&](const std::string& path) {
    DatasetSpec s;
    s.name = "d";
    s.path = path;
    return check_dataset(s);
  };
  EXPECT_FALSE(why("synth:sphere:16"));
  EXPECT_FALSE(why((dir / "head.nii.gz").string())) << "a known suffix looks usable until read";
  ASSERT_TRUE(why((dir / "missing.nrrd").string()));
  EXPECT_NE(why((dir / "missing.nrrd").string())->find("does not exist"), std::string::npos);
  ASSERT_TRUE(why((dir / "table.csv").string()));
  EXPECT_NE(why((dir / "table.csv").string())->find("not recognised"), std::string::npos);
  EXPECT_TRUE(why((dir / "empty_folder").string())) << "a folder without DICOM";
  // --data-dir skips hidden entries (uploads in progress) and offers the volumes by name.
  std::ofstream(dir / ".upload-1-abc.part") << "NRRD";
  std::ofstream(dir / "foot_8x8x8_uint8.raw") << std::string(512, '\0');
  std::vector<std::string> problems;
  const auto specs = scan_data_dir(dir.string(), &problems);
  std::vector<std::string> names;
  for (const auto& s : specs) names.push_back(s.name);
  EXPECT_EQ(names, (std::vector<std::string>{"foot_8x8x8_uint8", "head"}));
  EXPECT_EQ(problems.size(), 1u) << "the folder without DICOM is reported";
  fs::remove_all(dir);
}

TEST(Upload, FormatFromTheMagicBytes) {
  EXPECT_EQ(upload_format("NRRD0004\ntype: float\n"), ".nrrd");
  EXPECT_EQ(upload_format(std::string("\x1f\x8b\x08\x00", 4)), ".nii.gz");
  EXPECT_EQ(upload_format(std::string("PK\x03\x04rest", 8)), ".zip");
  std::string nii(352, '\0');
  nii[0] = 0x5c;  // 348 little endian
  nii[1] = 0x01;
  nii.replace(344, 4, std::string("n+1\0", 4));
  EXPECT_EQ(upload_format(nii), ".nii");
  std::string big = nii;
  big[0] = 0;
  big[3] = 0x5c;
  big[2] = 0x01;
  big[1] = 0;
  EXPECT_EQ(upload_format(big), ".nii") << "big-endian NIfTI";
  std::string pair = nii;
  pair.replace(344, 4, std::string("ni1\0", 4));
  EXPECT_EQ(upload_format(pair), "") << "a header whose samples are in a second file";
  EXPECT_EQ(upload_format(nii.substr(0, 300)), "") << "too short for a header";
  EXPECT_EQ(upload_format("%PDF-1.4"), "");
  EXPECT_EQ(upload_format(""), "");
}

TEST(Registry, WithoutPathKeepsFileNamesOnly) {
  EXPECT_EQ(without_path("/srv/data/ct1/IM0003: truncated", "/srv/data/ct1"), "ct1/IM0003: truncated");
  EXPECT_EQ(without_path("cannot open /srv/data/x.nii", "/srv/data/x.nii"), "cannot open x.nii");
  EXPECT_EQ(without_path("synth fails", "synth:sphere:4"), "synth fails");
}

class StaticFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    char tmpl[] = "/tmp/isowave-web-XXXXXX";
    ASSERT_NE(mkdtemp(tmpl), nullptr);
    dir_ = tmpl;
    root_ = dir_ + "/web";
    fs::create_directories(root_ + "/js");
    std::ofstream(root_ + "/index.html") << "<html>index</html>";
    std::ofstream(root_ + "/js/app.js") << "app";
    std::ofstream(dir_ + "/secret.txt") << "secret";
    fs::create_symlink(dir_ + "/secret.txt", root_ + "/link.txt");
    root_canon_ = fs::canonical(root_).string();
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string dir_, root_, root_canon_;
};

TEST_F(StaticFiles, ServesFilesUnderTheRoot) {
  EXPECT_EQ(resolve_static_path(root_, "/"), root_canon_ + "/index.html");
  EXPECT_EQ(resolve_static_path(root_, "/index.html?x=1"), root_canon_ + "/index.html");
  EXPECT_EQ(resolve_static_path(root_, "/js/app.js"), root_canon_ + "/js/app.js");
  EXPECT_EQ(resolve_static_path(root_, "/js/"), std::nullopt) << "no index.html in js/";
  EXPECT_EQ(resolve_static_path(root_, "/missing.html"), std::nullopt);
  EXPECT_EQ(content_type_for("a/index.html"), "text/html; charset=utf-8");
}

TEST_F(StaticFiles, RefusesEveryWayOut) {
  const std::string abs = "/" + dir_ + "/secret.txt";  // "//tmp/.../secret.txt"
  for (const std::string t : {"/../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E/secret.txt", "/js/../../secret.txt",
                              "/js/%2e%2e/%2e%2e/secret.txt", "//etc/passwd", abs.c_str(), "/..%5csecret.txt",
                              "/js\\..\\..\\secret.txt", "/index.html%00.txt", "/./index.html", "/link.txt",
                              "/%zz", "index.html", ""}) {
    EXPECT_EQ(resolve_static_path(root_, t), std::nullopt) << "served '" << t << "'";
  }
  EXPECT_EQ(resolve_static_path(root_, std::string_view("/index.html\0x", 13)), std::nullopt) << "raw NUL";
}

TEST(Http, QueryParamAndPercentDecoding) {
  EXPECT_EQ(query_param("/ws?dataset=foot&token=a%20b", "token"), "a b");
  EXPECT_EQ(query_param("/ws?dataset=foot&token=a%20b", "dataset"), "foot");
  EXPECT_EQ(query_param("/ws?dataset=foot", "token"), std::nullopt);
  EXPECT_EQ(query_param("/ws", "dataset"), std::nullopt);
  EXPECT_EQ(query_param("/ws?xdataset=1&dataset=2", "dataset"), "2") << "keys match whole";
  EXPECT_EQ(percent_decode("%2e%2E"), "..");
  EXPECT_EQ(percent_decode("%2"), std::nullopt);
  EXPECT_EQ(percent_decode("%00"), std::nullopt);
}

TEST(Http, ConstantTimeEqual) {
  EXPECT_TRUE(constant_time_equal("secret", "secret"));
  EXPECT_FALSE(constant_time_equal("secret", "secreT"));
  EXPECT_FALSE(constant_time_equal("secret", "secret2"));
  EXPECT_FALSE(constant_time_equal("secret", ""));
  EXPECT_FALSE(constant_time_equal("", "x"));
  EXPECT_TRUE(constant_time_equal("", ""));
}

TEST(Http, NpyFloat32HeaderShapeAndAlignment) {
  const int h = 3, w = 5;
  std::vector<float> data(h * w);
  for (int i = 0; i < h * w; ++i) data[i] = float(i) * 0.5f;
  data[7] = std::numeric_limits<float>::infinity();
  const std::string npy = npy_float32(data, h, w);
  ASSERT_GE(npy.size(), 10u);
  ASSERT_EQ(npy.substr(0, 6), "\x93NUMPY");
  EXPECT_EQ(npy[6], 1);
  EXPECT_EQ(npy[7], 0);
  const std::size_t hlen = std::uint8_t(npy[8]) | (std::size_t(std::uint8_t(npy[9])) << 8);
  const std::size_t data_at = 10 + hlen;
  EXPECT_EQ(data_at % 64, 0u) << "the data must start 64-byte aligned";
  const std::string header = npy.substr(10, hlen);
  EXPECT_NE(header.find("'descr': '<f4'"), std::string::npos) << header;
  EXPECT_NE(header.find("'fortran_order': False"), std::string::npos) << header;
  EXPECT_NE(header.find("'shape': (3, 5)"), std::string::npos) << header;
  EXPECT_EQ(header.back(), '\n');
  ASSERT_EQ(npy.size(), data_at + data.size() * 4);
  std::vector<float> back(data.size());
  std::memcpy(back.data(), npy.data() + data_at, back.size() * 4);
  EXPECT_EQ(back, data);
}

}  // namespace
}  // namespace iso::server
