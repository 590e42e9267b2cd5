// Images: PNG files (zlib, no other library), filmstrips and box-filter downscaling.

#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstring>
#include <string>

#include "render/render.hpp"

namespace dmc::render {

namespace {

void check_image(const Image& image, const char* what) {
  if (image.width <= 0 || image.height <= 0 ||
      image.rgb.size() != 3 * static_cast<std::size_t>(image.width) * static_cast<std::size_t>(image.height)) {
    throw RenderError(std::string(what) + ": the image is " + std::to_string(image.width) + "x" +
                      std::to_string(image.height) + " with " + std::to_string(image.rgb.size()) +
                      " bytes, not a non-empty RGB image");
  }
}

void put_u32(std::string& out, std::uint32_t v) {
  for (int shift = 24; shift >= 0; shift -= 8) out.push_back(static_cast<char>((v >> shift) & 0xff));
}

// A chunk: length, type, data, and the CRC-32 of type and data (zlib's crc32 is PNG's).
void put_chunk(std::string& out, const char* type, const unsigned char* data, std::size_t size) {
  put_u32(out, static_cast<std::uint32_t>(size));
  const std::size_t start = out.size();
  out.append(type, 4);
  out.append(reinterpret_cast<const char*>(data), size);
  const auto crc = crc32(0L, reinterpret_cast<const Bytef*>(out.data() + start), static_cast<uInt>(size + 4));
  put_u32(out, static_cast<std::uint32_t>(crc));
}

}  // namespace

void write_png(const Image& image, const std::filesystem::path& path) {
  check_image(image, ("write_png " + path.string()).c_str());
  // Each row: filter byte 0 (none), then its pixels.
  const std::size_t row = 3 * static_cast<std::size_t>(image.width);
  std::vector<unsigned char> raw((row + 1) * static_cast<std::size_t>(image.height));
  for (int y = 0; y < image.height; ++y) {
    raw[y * (row + 1)] = 0;
    std::memcpy(&raw[y * (row + 1) + 1], image.pixel(0, y), row);
  }
  uLongf packed_size = compressBound(static_cast<uLong>(raw.size()));
  std::vector<unsigned char> packed(packed_size);
  if (compress2(packed.data(), &packed_size, raw.data(), static_cast<uLong>(raw.size()), Z_DEFAULT_COMPRESSION) != Z_OK) {
    throw RenderError("cannot write PNG " + path.string() + ": zlib failed to compress the image");
  }
  std::string png("\x89PNG\r\n\x1a\n", 8);
  // IHDR: size, bit depth 8, colour type 2 (RGB), compression 0, filter 0, no interlace.
  std::string header;
  put_u32(header, static_cast<std::uint32_t>(image.width));
  put_u32(header, static_cast<std::uint32_t>(image.height));
  header += std::string("\x08\x02\x00\x00\x00", 5);
  put_chunk(png, "IHDR", reinterpret_cast<const unsigned char*>(header.data()), header.size());
  put_chunk(png, "IDAT", packed.data(), packed_size);
  put_chunk(png, "IEND", nullptr, 0);

  // Beside the target (same file system, so the rename is atomic), named per process.
  const std::filesystem::path temporary = path.string() + ".tmp." + std::to_string(::getpid());
  std::FILE* file = std::fopen(temporary.c_str(), "wb");
  if (file == nullptr) throw RenderError("cannot write PNG " + path.string() + ": " + std::strerror(errno));
  const bool written = std::fwrite(png.data(), 1, png.size(), file) == png.size();
  int error = written ? 0 : errno;
  if (std::fclose(file) != 0 && error == 0) error = errno;
  if (!written || error != 0) {
    std::remove(temporary.c_str());
    throw RenderError("cannot write PNG " + path.string() + ": " + std::strerror(error != 0 ? error : EIO));
  }
  std::error_code ec;
  std::filesystem::rename(temporary, path, ec);
  if (ec) {
    std::remove(temporary.c_str());
    throw RenderError("cannot write PNG " + path.string() + ": " + ec.message());
  }
}

Image filmstrip(const std::vector<Image>& frames, int gap, const std::array<unsigned char, 3>& background) {
  if (frames.empty()) throw RenderError("filmstrip: no frames");
  if (gap < 0) throw RenderError("filmstrip: the gap must not be negative, not " + std::to_string(gap));
  const int w = frames.front().width, h = frames.front().height;
  for (std::size_t i = 0; i < frames.size(); ++i) {
    check_image(frames[i], "filmstrip");
    if (frames[i].width != w || frames[i].height != h) {
      throw RenderError("filmstrip: frame " + std::to_string(i) + " is " + std::to_string(frames[i].width) + "x" +
                        std::to_string(frames[i].height) + ", frame 0 is " + std::to_string(w) + "x" +
                        std::to_string(h));
    }
  }
  const int n = static_cast<int>(frames.size());
  Image out;
  out.width = n * w + (n - 1) * gap;
  out.height = h;
  out.rgb.resize(3 * static_cast<std::size_t>(out.width) * h);
  for (std::size_t i = 0; i < out.rgb.size(); i += 3) std::memcpy(&out.rgb[i], background.data(), 3);
  for (int i = 0; i < n; ++i) {
    for (int y = 0; y < h; ++y) std::memcpy(out.pixel(i * (w + gap), y), frames[i].pixel(0, y), 3 * static_cast<std::size_t>(w));
  }
  return out;
}

Image downscale(const Image& image, int factor) {
  check_image(image, "downscale");
  if (factor < 1 || factor > image.width || factor > image.height) {
    throw RenderError("downscale: the factor must be in [1, " + std::to_string(std::min(image.width, image.height)) +
                      "] for a " + std::to_string(image.width) + "x" + std::to_string(image.height) +
                      " image, not " + std::to_string(factor));
  }
  Image out;
  out.width = image.width / factor;
  out.height = image.height / factor;
  out.rgb.resize(3 * static_cast<std::size_t>(out.width) * out.height);
  const std::uint64_t block = static_cast<std::uint64_t>(factor) * factor;
  for (int y = 0; y < out.height; ++y) {
    for (int x = 0; x < out.width; ++x) {
      std::uint64_t sum[3] = {0, 0, 0};
      for (int dy = 0; dy < factor; ++dy) {
        const unsigned char* p = image.pixel(x * factor, y * factor + dy);
        for (int dx = 0; dx < factor; ++dx, p += 3) {
          sum[0] += p[0];
          sum[1] += p[1];
          sum[2] += p[2];
        }
      }
      unsigned char* q = out.pixel(x, y);
      for (int c = 0; c < 3; ++c) q[c] = static_cast<unsigned char>((sum[c] + block / 2) / block);
    }
  }
  return out;
}

}  // namespace dmc::render
