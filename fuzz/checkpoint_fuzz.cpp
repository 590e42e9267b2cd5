// libFuzzer target: the checkpoint reader and the agent loader. Every input is either
// loaded, leaving an agent that acts and trains, or rejected with a CheckpointError
// that names the source; any other outcome (a crash, a sanitizer report, another
// exception, a message of another form) is a finding.

#include <cstdint>
#include <cstring>
#include <vector>

#include "fuzz/fuzz_agent.hpp"

namespace {

void load(std::vector<char> bytes) {
  // A new agent for every input, so that a finding reproduces from its input alone.
  fuzz::FuzzAgent a(fuzz::config(), fuzz::kSteps);
  try {
    const bmpc::io::CheckpointReader reader(std::move(bytes), "fuzz", fuzz::header());
    bmpc::load_checkpoint(a, reader);
  } catch (const bmpc::CheckpointError& e) {
    constexpr char prefix[] = "checkpoint fuzz: ";
    if (std::strncmp(e.what(), prefix, sizeof(prefix) - 1) != 0 || std::strlen(e.what()) < sizeof(prefix) + 5) {
      __builtin_trap();  // not a clear error
    }
    return;
  }
  // Accepted: the agent must work. Errors it reports (say, no episode long enough to
  // sample from) are fine; crashes and other exceptions are not.
  try {
    bmpc::PointMass env;
    const auto obs = env.reset(1);
    if (!a.act(obs, true, true, bmpc::ActingPolicy::planner).action.allFinite()) __builtin_trap();
    if (!a.act(obs, true, false, bmpc::ActingPolicy::network).action.allFinite()) __builtin_trap();
    if (a.buffer().num_episodes() > 0) a.update();
  } catch (const bmpc::Error&) {
  }
}

// Makes the envelope valid (magic, version, sizes, payload length, checksum) so that
// mutations reach the section table and the checks of the contents.
std::vector<char> with_valid_envelope(std::vector<char> bytes) {
  constexpr std::size_t payload_at = 8 + 4 + 4 + 36 + 8;
  const auto h = fuzz::header();
  std::memcpy(bytes.data(), bmpc::io::checkpoint_magic, 8);
  std::memcpy(bytes.data() + 8, &h.version, 4);
  std::memcpy(bytes.data() + 12, &h.scalar_bytes, 4);
  std::memcpy(bytes.data() + 16, h.dims.data(), 36);
  const std::uint64_t size = bytes.size() - payload_at - 8;
  std::memcpy(bytes.data() + payload_at - 8, &size, 8);
  const std::uint64_t sum = bmpc::io::fnv1a(std::string_view(bytes.data() + payload_at, size));
  std::memcpy(bytes.data() + bytes.size() - 8, &sum, 8);
  return bytes;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::vector<char> bytes(reinterpret_cast<const char*>(data), reinterpret_cast<const char*>(data) + size);
  if (size >= 8 + 4 + 4 + 36 + 8 + 8) load(with_valid_envelope(bytes));
  load(std::move(bytes));
  return 0;
}
