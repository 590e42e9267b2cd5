// libFuzzer target: the metrics.csv check a resumed run makes before it trims the file to
// the size its checkpoint recorded. Input: that size (8 bytes), then the file's text. The
// result must be a prefix of the text that starts with the header and ends a line, or
// an Error that names the file.

#include <cstdint>
#include <cstring>
#include <string_view>

#include "bmpc/agent.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 8) return 0;
  std::int64_t bytes = 0;
  std::memcpy(&bytes, data, 8);
  const std::string_view text(reinterpret_cast<const char*>(data) + 8, size - 8);
  try {
    const std::string_view kept = bmpc::metrics_prefix(text, bytes, "fuzz.csv");
    if (kept.data() != text.data() || kept.size() != static_cast<std::uint64_t>(bytes) || kept.back() != '\n' ||
        kept.substr(0, bmpc::metrics_header().size()) != bmpc::metrics_header()) {
      __builtin_trap();
    }
  } catch (const bmpc::Error& e) {
    if (std::strncmp(e.what(), "fuzz.csv: ", 10) != 0) __builtin_trap();
  }
  return 0;
}
