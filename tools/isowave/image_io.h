#pragma once
/// \file image_io.h
/// Writing frames and buffers: PNG (zlib), JPEG (libjpeg-turbo) and NumPy .npy files.

#include <cstdint>
#include <span>
#include <string>
#include <vector>

namespace iso {

/// 8-bit RGB, row 0 at the top. Throws std::runtime_error naming the path on failure.
void write_png(const std::string& path, int width, int height, std::span<const std::uint8_t> rgb);
/// JPEG-encodes 8-bit RGB (quality 1..100).
std::vector<std::uint8_t> encode_jpeg(int width, int height, std::span<const std::uint8_t> rgb, int quality);
void write_jpeg(const std::string& path, int width, int height, std::span<const std::uint8_t> rgb, int quality);
/// `path` ends in `suffix`.
bool has_suffix(const std::string& path, const std::string& suffix);
/// The image formats write_image knows: .png, .jpg, .jpeg.
bool is_image_path(const std::string& path);
/// Writes by extension: .png, .jpg/.jpeg; throws std::invalid_argument for anything else.
void write_image(const std::string& path, int width, int height, std::span<const std::uint8_t> rgb, int quality = 92);
/// A float32 C-order array of the given shape as a version-1 .npy file.
void write_npy(const std::string& path, const std::vector<std::size_t>& shape, std::span<const float> data);

}  // namespace iso
