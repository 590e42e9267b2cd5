#pragma once
/// \file
/// \brief Whole-file reads and durable atomic writes, shared by checkpoints, exported
/// models and metrics.csv.

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <string_view>
#include <system_error>
#include <vector>

#if __has_include(<fcntl.h>) && __has_include(<unistd.h>)
#include <fcntl.h>
#include <unistd.h>
/// 1 where POSIX file calls (open, fsync) are available: saves are then durable.
#define BMPC_POSIX_FILES 1
#else
/// 0 where POSIX file calls are not available: saves use the standard library alone.
#define BMPC_POSIX_FILES 0
#endif

#include "bmpc/core/error.hpp"

namespace bmpc::io {

/// The bytes of the file at `path`, or nothing when it cannot be opened or read whole.
inline std::optional<std::vector<char>> read_file(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary | std::ios::ate);
  if (!in) return std::nullopt;
  const std::streamoff size = in.tellg();
  if (size < 0) return std::nullopt;
  std::vector<char> bytes(static_cast<std::size_t>(size));
  in.seekg(0);
  in.read(bytes.data(), size);
  if (in.gcount() != size) return std::nullopt;
  return bytes;
}

namespace detail {

#if BMPC_POSIX_FILES
// Flushes a folder's entries (a rename in it) to the disk; errors are ignored where the
// file system cannot sync folders.
inline void sync_folder(const std::filesystem::path& folder) noexcept {
  const std::string name = folder.empty() ? std::string(".") : folder.string();
  const int fd = ::open(name.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd < 0) return;
  (void)::fsync(fd);
  (void)::close(fd);
}
#endif

}  // namespace detail

/// \brief Writes `bytes` to `path` + ".tmp", then renames it to `path`: an interrupted or
/// failed write leaves the previous file as it was, and no temporary file after a
/// failure. On POSIX systems the file is synced before the rename and its folder after
/// it, so that once this returns the new file survives a power cut. Throws Error
/// starting with `what` (e.g. "checkpoint") when the file cannot be opened, written in
/// full (a full disk) or renamed.
inline void write_file_atomically(const std::filesystem::path& path, const std::string& what,
                                  std::string_view bytes) {
  std::filesystem::path tmp = path;
  tmp += ".tmp";
  auto fail_write = [&](const std::string& detail) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw Error(what + ": writing " + tmp.string() + " failed" + detail);
  };
#if BMPC_POSIX_FILES
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
  if (fd < 0) throw Error(what + ": cannot open " + tmp.string() + " for writing: " + std::strerror(errno));
  std::size_t done = 0;
  while (done < bytes.size()) {
    const ::ssize_t n = ::write(fd, bytes.data() + done, bytes.size() - done);
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) {
      const std::string why = n < 0 ? std::strerror(errno) : "no progress";
      (void)::close(fd);
      fail_write(" (disk full?): " + why);
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(fd) != 0) {
    const std::string why = std::strerror(errno);
    (void)::close(fd);
    fail_write(": fsync: " + why);
  }
  if (::close(fd) != 0) fail_write(std::string(": close: ") + std::strerror(errno));
  detail::sync_folder(path.parent_path());
#else
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(what + ": cannot open " + tmp.string() + " for writing");
    out.write(bytes.data(), static_cast<std::streamsize>(bytes.size()));
    out.close();  // flushes: a full disk shows here at the latest
    if (!out) fail_write(" (disk full?)");
  }
#endif
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw Error(what + ": cannot rename " + tmp.string() + " to " + path.string() + ": " + ec.message());
#if BMPC_POSIX_FILES
  detail::sync_folder(path.parent_path());
#endif
}

/// \brief Keeps the file at `path` also under the name `kept`, atomically: a hard link
/// (a copy where the file system has none) to `kept` + ".tmp", renamed onto `kept`. A
/// later atomic write of `path` replaces only `path`'s name, so `kept` stays the file as
/// it was. Throws Error starting with `what` when neither link nor copy can be made.
inline void keep_file_as(const std::filesystem::path& path, const std::filesystem::path& kept,
                         const std::string& what) {
  std::filesystem::path tmp = kept;
  tmp += ".tmp";
  std::error_code ec;
  std::filesystem::remove(tmp, ec);
  std::filesystem::create_hard_link(path, tmp, ec);
  if (ec) std::filesystem::copy_file(path, tmp, std::filesystem::copy_options::overwrite_existing, ec);
  if (!ec) std::filesystem::rename(tmp, kept, ec);
  if (ec) {
    std::error_code ignored;
    std::filesystem::remove(tmp, ignored);
    throw Error(what + ": cannot keep " + path.string() + " as " + kept.string() + ": " + ec.message());
  }
#if BMPC_POSIX_FILES
  detail::sync_folder(kept.parent_path());
#endif
}

}  // namespace bmpc::io
