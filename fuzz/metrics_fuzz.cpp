// libFuzzer target: the metrics.csv reader a resumed run uses to drop the rows written
// after its checkpoint. Input: the checkpoint's step and next evaluation step (8 bytes
// each), then the file's text. The result must be a prefix of the text that ends a line
// (or nothing), or an Error that names the file.

#include <cstdint>
#include <cstring>
#include <string_view>

#include "bmpc/agent.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 16) return 0;
  bmpc::RunState at;
  std::memcpy(&at.step, data, 8);
  std::memcpy(&at.next_eval, data + 8, 8);
  const std::string_view text(reinterpret_cast<const char*>(data) + 16, size - 16);
  try {
    const std::string kept = bmpc::metrics_rows_up_to(text, at, "fuzz.csv");
    if (!kept.empty() && (text.substr(0, kept.size()) != kept || kept.back() != '\n')) __builtin_trap();
  } catch (const bmpc::Error& e) {
    if (std::strncmp(e.what(), "fuzz.csv: ", 10) != 0) __builtin_trap();
  }
  return 0;
}
