#pragma once
/// \file
/// \brief The checkpoint file format (docs/checkpoints.md): a header that identifies
/// the sizes and scalar type, named sections, and an FNV-1a checksum. Saving writes a
/// temporary file and renames it over the old one; loading validates the whole file
/// before anything is changed.

#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "bmpc/error.hpp"
#include "bmpc/io/file.hpp"
#include "bmpc/model/dims.hpp"

namespace bmpc {

/// A checkpoint that cannot be read: missing, truncated, corrupt or of other sizes.
class CheckpointError : public Error {
 public:
  using Error::Error;
};

namespace io {

/// The 8 bytes that open every checkpoint file, "BMPCCKPT" (no terminator).
inline constexpr char checkpoint_magic[8] = {'B', 'M', 'P', 'C', 'C', 'K', 'P', 'T'};
/// The format version written, and the only one read.
inline constexpr std::uint32_t checkpoint_version = 1;

/// FNV-1a, 64 bits.
inline std::uint64_t fnv1a(std::string_view bytes, std::uint64_t hash = 0xcbf29ce484222325ull) {
  for (unsigned char c : bytes) {
    hash ^= c;
    hash *= 0x100000001b3ull;
  }
  return hash;
}

/// What identifies a checkpoint's layout.
struct CheckpointHeader {
  std::uint32_t version = checkpoint_version;  ///< format version
  std::uint32_t scalar_bytes = 4;  ///< 4: float, 8: double
  std::array<std::int32_t, 9> dims{};  ///< the Dims fields in declaration order, obs … simnorm_group

  /// The header of an agent of sizes `d` with `scalar_bytes`-byte scalars.
  static CheckpointHeader of(const Dims& d, std::uint32_t scalar_bytes) {
    CheckpointHeader h;
    h.scalar_bytes = scalar_bytes;
    h.dims = {d.obs, d.action, d.latent, d.mlp, d.enc, d.num_enc_layers, d.num_q, d.num_bins, d.simnorm_group};
    return h;
  }
  /// Scalar type and sizes as text, e.g. "float obs=4 action=1 …" (for error messages).
  std::string describe() const {
    static const char* names[] = {"obs", "action", "latent", "mlp", "enc", "num_enc_layers",
                                  "num_q", "num_bins", "simnorm_group"};
    std::string out = scalar_bytes == 4 ? "float" : scalar_bytes == 8 ? "double" : "unknown scalar";
    for (std::size_t i = 0; i < dims.size(); ++i) out += std::string(" ") + names[i] + "=" + std::to_string(dims[i]);
    return out;
  }
};

/// Collects named sections and writes them atomically.
class CheckpointWriter {
 public:
  /// An empty checkpoint with `header`.
  explicit CheckpointWriter(const CheckpointHeader& header) : header_(header) {}

  /// Appends section `name` with a copy of the `bytes` bytes at `data`.
  void add(const std::string& name, const void* data, std::size_t bytes) {
    put<std::uint32_t>(static_cast<std::uint32_t>(name.size()));
    payload_.append(name);
    put<std::uint64_t>(bytes);
    payload_.append(static_cast<const char*>(data), bytes);
  }
  /// Appends section `name` with a raw copy of `count` values of type T.
  template <typename T>
  void add_values(const std::string& name, const T* values, std::size_t count) {
    add(name, values, count * sizeof(T));
  }

  /// Writes `path` + ".tmp", then renames it to `path`: an interrupted save leaves the
  /// previous checkpoint as it was. Throws bmpc::Error when the file cannot be written.
  void save(const std::filesystem::path& path) const {
    write_file_atomically(path, "checkpoint", [this](std::ostream& out) {
      out.write(checkpoint_magic, sizeof(checkpoint_magic));
      write(out, header_.version);
      write(out, header_.scalar_bytes);
      for (std::int32_t d : header_.dims) write(out, d);
      write(out, static_cast<std::uint64_t>(payload_.size()));
      out.write(payload_.data(), static_cast<std::streamsize>(payload_.size()));
      write(out, fnv1a(payload_));
    });
  }

 private:
  template <typename T>
  void put(T v) {
    payload_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  template <typename T>
  static void write(std::ostream& out, T v) {
    out.write(reinterpret_cast<const char*>(&v), sizeof(T));
  }

  CheckpointHeader header_;
  std::string payload_;
};

/// Reads and validates a whole checkpoint; sections are then read by name and size.
class CheckpointReader {
 public:
  /// Throws CheckpointError naming the path when the file is missing, truncated,
  /// corrupt, of another version, or not of `expected`'s sizes and scalar type.
  CheckpointReader(const std::filesystem::path& path, const CheckpointHeader& expected)
      : CheckpointReader(read_file(path), path.string(), expected) {}

  /// Validates checkpoint bytes held in memory; `source` names them in errors.
  CheckpointReader(std::vector<char> bytes, std::string source, const CheckpointHeader& expected)
      : path_(std::move(source)), bytes_(std::move(bytes)) {
    std::size_t at = 0;
    auto take = [&](void* dst, std::size_t n) {
      if (bytes_.size() - at < n) fail("the file is truncated");
      std::memcpy(dst, bytes_.data() + at, n);
      at += n;
    };
    char magic[8];
    take(magic, sizeof(magic));
    if (std::memcmp(magic, checkpoint_magic, sizeof(magic)) != 0) fail("not a bmpc checkpoint");
    CheckpointHeader header;
    take(&header.version, 4);
    if (header.version != checkpoint_version) {
      fail("format version " + std::to_string(header.version) + ", this library reads version " +
           std::to_string(checkpoint_version));
    }
    take(&header.scalar_bytes, 4);
    for (auto& d : header.dims) take(&d, 4);
    if (header.scalar_bytes != expected.scalar_bytes || header.dims != expected.dims) {
      fail("it holds an agent of " + header.describe() + ", expected " + expected.describe());
    }
    header_ = header;
    std::uint64_t size = 0;
    take(&size, 8);
    // Compared so that a huge stored size cannot overflow the sum.
    if (bytes_.size() - at < 8 || size > bytes_.size() - at - 8) fail("the file is truncated");
    const std::string_view payload(bytes_.data() + at, size);
    std::uint64_t checksum = 0;
    std::memcpy(&checksum, bytes_.data() + at + size, 8);
    if (bytes_.size() - at - 8 != size) fail("trailing bytes after the checksum");
    if (fnv1a(payload) != checksum) fail("checksum mismatch: the file is corrupt");
    // Sections: [u32 name length][name][u64 byte length][bytes].
    std::size_t p = 0;
    while (p < payload.size()) {
      std::uint32_t name_len = 0;
      std::uint64_t len = 0;
      if (payload.size() - p < 4) fail("malformed section table");
      std::memcpy(&name_len, payload.data() + p, 4);
      p += 4;
      if (payload.size() - p < name_len + 8ull) fail("malformed section table");
      std::string name(payload.data() + p, name_len);
      p += name_len;
      std::memcpy(&len, payload.data() + p, 8);
      p += 8;
      if (payload.size() - p < len) fail("malformed section " + name);
      if (!sections_.emplace(name, payload.substr(p, len)).second) fail("section '" + name + "' appears twice");
      p += len;
    }
  }

  // Sections are views into the reader's own bytes: moving keeps them valid, copying would not.
  CheckpointReader(const CheckpointReader&) = delete;
  CheckpointReader& operator=(const CheckpointReader&) = delete;
  CheckpointReader(CheckpointReader&&) = default;  ///< moves the bytes and their views

  /// The header read (equal to the one the reader expected).
  const CheckpointHeader& header() const noexcept { return header_; }

  /// Whether section `name` exists.
  bool has(const std::string& name) const { return sections_.count(name) != 0; }

  /// The bytes of a section, which must hold exactly `bytes`.
  std::string_view section(const std::string& name, std::size_t bytes) const {
    const auto it = sections_.find(name);
    if (it == sections_.end()) fail("section '" + name + "' is missing");
    if (it->second.size() != bytes) {
      fail("section '" + name + "' holds " + std::to_string(it->second.size()) + " bytes, expected " +
           std::to_string(bytes));
    }
    return it->second;
  }
  /// A section's size in bytes (0 when absent).
  std::size_t size_of(const std::string& name) const {
    const auto it = sections_.find(name);
    return it == sections_.end() ? 0 : it->second.size();
  }
  /// Copies section `name` into `out`; it must hold exactly `count` values of type T.
  template <typename T>
  void read_values(const std::string& name, T* out, std::size_t count) const {
    const std::string_view s = section(name, count * sizeof(T));
    std::memcpy(out, s.data(), s.size());
  }

  /// Throws CheckpointError naming the file and the reason `why`.
  [[noreturn]] void fail(const std::string& why) const {
    throw CheckpointError("checkpoint " + path_ + ": " + why);
  }

 private:
  static std::vector<char> read_file(const std::filesystem::path& path) {
    auto bytes = io::read_file(path);
    if (!bytes) throw CheckpointError("checkpoint " + path.string() + ": cannot open or read the file");
    return std::move(*bytes);
  }

  std::string path_;
  CheckpointHeader header_;
  std::vector<char> bytes_;
  std::map<std::string, std::string_view> sections_;
};

}  // namespace io
}  // namespace bmpc
