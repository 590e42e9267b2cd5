#pragma once
/// \file
/// \brief Whole-file reads and atomic writes, shared by checkpoints and metrics.csv.

#include <filesystem>
#include <fstream>
#include <optional>
#include <string>
#include <system_error>
#include <vector>

#include "bmpc/error.hpp"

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

/// Calls `write(std::ostream&)` on `path` + ".tmp", then renames it to `path`: an
/// interrupted or failed write leaves the previous file as it was, and no temporary
/// file after a failure. Throws Error starting with `what` (e.g. "checkpoint") when the
/// file cannot be opened, written in full (a full disk) or renamed.
template <typename Write>
void write_file_atomically(const std::filesystem::path& path, const std::string& what, Write&& write) {
  std::filesystem::path tmp = path;
  tmp += ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) throw Error(what + ": cannot open " + tmp.string() + " for writing");
    write(out);
    out.close();  // flushes: a full disk shows here at the latest
    if (!out) {
      std::error_code ignored;
      std::filesystem::remove(tmp, ignored);
      throw Error(what + ": writing " + tmp.string() + " failed (disk full?)");
    }
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw Error(what + ": cannot rename " + tmp.string() + " to " + path.string() + ": " + ec.message());
}

}  // namespace bmpc::io
