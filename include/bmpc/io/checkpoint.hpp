#pragma once
/// \file
/// \brief The file format of checkpoints and exported models (docs/checkpoints.md): a
/// header that identifies the byte order, the kind of file, the scalar type and the
/// sizes; named sections; an FNV-1a checksum. Saving writes a temporary file, syncs it
/// and renames it over the old one; loading validates the whole file before anything
/// is changed. The state visitors here save, check and load the state of components
/// (bmpc/io/state.hpp).

#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

#include "bmpc/core/dims.hpp"
#include "bmpc/core/error.hpp"
#include "bmpc/io/config_text.hpp"
#include "bmpc/io/file.hpp"
#include "bmpc/io/state.hpp"

namespace bmpc {

/// A checkpoint that cannot be read: missing, truncated, corrupt or of other sizes.
class CheckpointError : public Error {
 public:
  using Error::Error;
};

namespace io {

/// The 8 bytes that open every file, "BMPCCKPT" (no terminator).
inline constexpr char checkpoint_magic[8] = {'B', 'M', 'P', 'C', 'C', 'K', 'P', 'T'};
/// The format version written, and the only one read.
inline constexpr std::uint32_t checkpoint_version = 2;
/// Written in the writer's byte order: a reader of the other order sees 0x04030201.
inline constexpr std::uint32_t byte_order_mark = 0x01020304u;

/// FNV-1a, 64 bits.
inline std::uint64_t fnv1a(std::string_view bytes, std::uint64_t hash = 0xcbf29ce484222325ull) {
  for (unsigned char c : bytes) {
    hash ^= c;
    hash *= 0x100000001b3ull;
  }
  return hash;
}

/// What a file holds.
enum class FileKind : std::uint32_t {
  checkpoint = 1,  ///< a training run: model, learner, planner, agent, trainer, buffer
  model = 2,       ///< an exported inference model (export_policy): weights and settings
};

/// The name of a file kind, for messages.
inline const char* describe(FileKind kind) {
  switch (kind) {
    case FileKind::checkpoint: return "a training checkpoint";
    case FileKind::model: return "an exported model";
  }
  return "an unknown kind of file";
}

/// What identifies a file's layout.
struct FileHeader {
  FileKind kind = FileKind::checkpoint;  ///< what the file holds
  std::uint32_t scalar_bytes = 4;        ///< 4: float, 8: double
  std::array<std::int32_t, Dims::field_count> dims{};  ///< the Dims fields in declaration order

  /// The header of a file of `kind` for sizes `d` with `scalar_bytes`-byte scalars.
  static FileHeader of(FileKind kind, const Dims& d, std::uint32_t scalar_bytes) {
    FileHeader h;
    h.kind = kind;
    h.scalar_bytes = scalar_bytes;
    const auto f = d.fields();
    for (std::size_t i = 0; i < f.size(); ++i) h.dims[i] = f[i];
    return h;
  }
  /// The sizes as a Dims.
  Dims sizes() const {
    std::array<int, Dims::field_count> f{};
    for (std::size_t i = 0; i < f.size(); ++i) f[i] = dims[i];
    return Dims::from_fields(f);
  }
  /// Scalar type and sizes as text, e.g. "float obs=4 action=1 …" (for error messages).
  std::string describe_layout() const {
    std::string out = scalar_bytes == 4 ? "float" : scalar_bytes == 8 ? "double" : "unknown scalar";
    for (std::size_t i = 0; i < dims.size(); ++i) {
      out += std::string(" ") + Dims::field_names[i] + "=" + std::to_string(dims[i]);
    }
    return out;
  }
};

/// Collects named sections and writes them atomically.
class CheckpointWriter {
 public:
  /// An empty file with `header`.
  explicit CheckpointWriter(const FileHeader& header) : header_(header) {}

  /// Appends section `name` with a copy of the `bytes` bytes at `data`.
  void add(std::string_view name, const void* data, std::size_t bytes) {
    put<std::uint32_t>(static_cast<std::uint32_t>(name.size()));
    payload_.append(name);
    put<std::uint64_t>(bytes);
    if (bytes > 0) payload_.append(static_cast<const char*>(data), bytes);
  }
  /// Appends section `name` with a raw copy of `count` values of type T.
  template <typename T>
  void add_values(std::string_view name, const T* values, std::size_t count) {
    add(name, values, count * sizeof(T));
  }
  /// Appends section `name` holding `text`.
  void add_text(std::string_view name, std::string_view text) { add(name, text.data(), text.size()); }

  /// The whole file's bytes.
  std::string bytes() const {
    std::string out(checkpoint_magic, sizeof(checkpoint_magic));
    auto write = [&out](auto v) { out.append(reinterpret_cast<const char*>(&v), sizeof(v)); };
    write(checkpoint_version);
    write(byte_order_mark);
    write(static_cast<std::uint32_t>(header_.kind));
    write(header_.scalar_bytes);
    write(static_cast<std::uint32_t>(header_.dims.size()));
    for (std::int32_t d : header_.dims) write(d);
    write(static_cast<std::uint64_t>(payload_.size()));
    out.append(payload_);
    write(fnv1a(payload_));
    return out;
  }

  /// Writes `path` atomically and durably (io::write_file_atomically): an interrupted
  /// save leaves the previous file as it was. Throws bmpc::Error when it cannot be written.
  void save(const std::filesystem::path& path) const { write_file_atomically(path, "checkpoint", bytes()); }

 private:
  template <typename T>
  void put(T v) {
    payload_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }

  FileHeader header_;
  std::string payload_;
};

/// Reads and validates a whole file; sections are then read by name and size.
class CheckpointReader {
 public:
  /// Throws CheckpointError naming the path when the file is missing, truncated,
  /// corrupt, of another byte order or version.
  explicit CheckpointReader(const std::filesystem::path& path) : CheckpointReader(read(path), path.string()) {}

  /// Validates file bytes held in memory; `source` names them in errors.
  CheckpointReader(std::vector<char> bytes, std::string source) : path_(std::move(source)), bytes_(std::move(bytes)) {
    std::size_t at = 0;
    auto take = [&](void* dst, std::size_t n) {
      if (bytes_.size() - at < n) fail("the file is truncated");
      std::memcpy(dst, bytes_.data() + at, n);
      at += n;
    };
    char magic[8];
    take(magic, sizeof(magic));
    if (std::memcmp(magic, checkpoint_magic, sizeof(magic)) != 0) fail("not a bmpc checkpoint or model file");
    std::uint32_t version = 0, order = 0, kind = 0, count = 0;
    take(&version, 4);
    if (version != checkpoint_version) {
      if (version == 1) fail("format version 1, written by an older bmpc; this library reads version 2");
      fail("format version " + std::to_string(version) + ", this library reads version " +
           std::to_string(checkpoint_version));
    }
    take(&order, 4);
    if (order != byte_order_mark) {
      fail(order == 0x04030201u ? "written on a machine of the other byte order" : "invalid byte-order mark");
    }
    take(&kind, 4);
    if (kind != static_cast<std::uint32_t>(FileKind::checkpoint) && kind != static_cast<std::uint32_t>(FileKind::model)) {
      fail("unknown file kind " + std::to_string(kind));
    }
    header_.kind = static_cast<FileKind>(kind);
    take(&header_.scalar_bytes, 4);
    take(&count, 4);
    if (count != header_.dims.size()) {
      fail("its header holds " + std::to_string(count) + " sizes, expected " + std::to_string(header_.dims.size()));
    }
    for (auto& d : header_.dims) take(&d, 4);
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

  /// The header read.
  const FileHeader& header() const noexcept { return header_; }
  /// The path or name the bytes came from.
  const std::string& source() const noexcept { return path_; }

  /// Throws CheckpointError unless the file holds sizes `d` with `scalar_bytes`-byte scalars.
  void require_layout(const Dims& d, std::uint32_t scalar_bytes) const {
    const FileHeader expected = FileHeader::of(header_.kind, d, scalar_bytes);
    if (header_.scalar_bytes != scalar_bytes || header_.dims != expected.dims) {
      fail("it holds " + header_.describe_layout() + ", expected " + expected.describe_layout());
    }
  }
  /// Throws CheckpointError unless the file is of `kind`.
  void require_kind(FileKind kind) const {
    if (header_.kind != kind) fail(std::string("it is ") + describe(header_.kind) + ", expected " + describe(kind));
  }

  /// Whether section `name` exists.
  bool has(std::string_view name) const { return sections_.find(name) != sections_.end(); }

  /// The bytes of a section, which must hold exactly `bytes`.
  std::string_view section(std::string_view name, std::size_t bytes) const {
    const std::string_view s = section(name);
    if (s.size() != bytes) {
      fail("section '" + std::string(name) + "' holds " + std::to_string(s.size()) + " bytes, expected " +
           std::to_string(bytes));
    }
    return s;
  }
  /// The bytes of a section of any size.
  std::string_view section(std::string_view name) const {
    const auto it = sections_.find(name);
    if (it == sections_.end()) fail("section '" + std::string(name) + "' is missing");
    return it->second;
  }
  /// A section's size in bytes (0 when absent).
  std::size_t size_of(std::string_view name) const {
    const auto it = sections_.find(name);
    return it == sections_.end() ? 0 : it->second.size();
  }
  /// Copies section `name` into `out`; it must hold exactly `count` values of type T.
  template <typename T>
  void read_values(std::string_view name, T* out, std::size_t count) const {
    const std::string_view s = section(name, count * sizeof(T));
    if (!s.empty()) std::memcpy(out, s.data(), s.size());
  }

  /// Throws CheckpointError naming the file and the reason `why`.
  [[noreturn]] void fail(const std::string& why) const { throw CheckpointError("checkpoint " + path_ + ": " + why); }

 private:
  static std::vector<char> read(const std::filesystem::path& path) {
    auto bytes = io::read_file(path);
    if (!bytes) throw CheckpointError("checkpoint " + path.string() + ": cannot open or read the file");
    return std::move(*bytes);
  }

  std::string path_;
  FileHeader header_;
  std::vector<char> bytes_;
  std::map<std::string, std::string_view, std::less<>> sections_;
};

// ---------------------------------------------------------------- state visitors

/// \brief Visitor: writes every state entry as a section of its name.
struct SectionWriter {
  CheckpointWriter& out;  ///< the file being written
  /// Writes one entry.
  template <typename T>
  void tensor(std::string_view name, std::span<T> values, Check, Kind) {
    out.add(name, values.data(), values.size_bytes());
  }
  /// Writes a generator's four state words.
  void generator(std::string_view name, const Rng& rng) { out.add_values(name, rng.state().data(), 4); }
};

/// \brief Visitor: checks that every state entry has a section of its name and size
/// whose values satisfy the entry's Check; throws CheckpointError naming the first
/// that does not.
struct SectionChecker {
  const CheckpointReader& in;  ///< the file read
  /// Checks one entry.
  template <typename T>
  void tensor(std::string_view name, std::span<T> values, Check check, Kind) const {
    using U = std::remove_const_t<T>;
    const std::string_view bytes = in.section(name, values.size_bytes());
    for (std::size_t i = 0; i < values.size(); ++i) {
      U x;
      std::memcpy(&x, bytes.data() + i * sizeof(U), sizeof(U));
      const char* why = nullptr;
      if (!state::satisfies(std::span<const U>(&x, 1), check, &why)) {
        in.fail("section '" + std::string(name) + "' is invalid: " + why);
      }
    }
  }
  /// Checks a generator's state (four words, not all zero).
  void generator(std::string_view name, const Rng&) const {
    Rng::State s{};
    in.read_values(name, s.data(), 4);
    if (!state::valid_generator(s)) in.fail("section '" + std::string(name) + "': the random generator state is all zero");
  }
};

/// \brief Visitor: copies every state entry from its section (after SectionChecker).
struct SectionReader {
  const CheckpointReader& in;  ///< the file read
  /// Reads one entry.
  template <typename T>
  void tensor(std::string_view name, std::span<T> values, Check, Kind) const {
    in.read_values(name, values.data(), values.size());
  }
  /// Reads a generator's state.
  void generator(std::string_view name, Rng& rng) const {
    Rng::State s{};
    in.read_values(name, s.data(), 4);
    rng.set_state(s);
  }
};

/// Writes the state of `components` into `out`.
template <typename... C>
void write_state(CheckpointWriter& out, const C&... components) {
  SectionWriter v{out};
  (components.visit_state(v), ...);
}

/// Checks that `in` holds valid state for `components`; throws CheckpointError otherwise.
template <typename... C>
void check_state(const CheckpointReader& in, const C&... components) {
  SectionChecker v{in};
  (components.visit_state(v), ...);
}

/// Copies the state of `components` from `in`; call check_state first.
template <typename... C>
void read_state(const CheckpointReader& in, C&... components) {
  SectionReader v{in};
  (components.visit_state(v), ...);
}

/// The configuration in text section `section` of `in`; throws CheckpointError (naming
/// the file, the section and the key) when it is missing or malformed.
template <typename Config>
Config read_config(const CheckpointReader& in, std::string_view section, UnknownKeys unknown = UnknownKeys::reject) {
  Config config;
  try {
    config_from_text(in.section(section), config, "section '" + std::string(section) + "'", unknown);
  } catch (const ConfigError& e) {
    in.fail(e.what());
  }
  return config;
}

}  // namespace io
}  // namespace bmpc
