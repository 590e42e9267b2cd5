// libFuzzer target: the checkpoint reader, the agent and trainer loader, and the
// deployment loaders (Policy, load_model). Every input is either loaded, leaving an
// agent that acts and trains (a policy and a model that act), or rejected with a
// CheckpointError that names the source; any other outcome (a crash, a sanitizer report, another
// exception, a message of another form) is a finding.

#include <cstdint>
#include <cstring>
#include <optional>
#include <vector>

#include "bmpc/deploy.hpp"
#include "fuzz/fuzz_agent.hpp"

namespace {
// Magic, version, byte order, kind, scalar size, size count, sizes, payload length.
constexpr std::size_t kPayloadAt = 8 + 5 * 4 + 4 * bmpc::Dims::field_count + 8;

void load(std::vector<char> bytes) {
  // A new agent for every input, so that a finding reproduces from its input alone.
  fuzz::FuzzAgent a(fuzz::config(), fuzz::kSteps);
  auto clear = [](const bmpc::CheckpointError& e) {
    constexpr char prefix[] = "checkpoint fuzz: ";
    if (std::strncmp(e.what(), prefix, sizeof(prefix) - 1) != 0 || std::strlen(e.what()) < sizeof(prefix) + 5) {
      __builtin_trap();  // not a clear error
    }
  };
  std::optional<bmpc::io::CheckpointReader> reader;
  try {
    reader.emplace(std::move(bytes), "fuzz");
  } catch (const bmpc::CheckpointError& e) {
    return clear(e);
  }
  const bmpc::Observation<4> obs = bmpc::PointMass{}.reset(1);
  // The deployment loaders read the same sections on their own.
  try {
    auto policy = bmpc::Policy<fuzz::kDims>::load(*reader);
    if (!policy.act(obs).allFinite()) __builtin_trap();
  } catch (const bmpc::CheckpointError& e) {
    clear(e);
  }
  try {
    auto file = bmpc::load_model<fuzz::kDims>(*reader);
    bmpc::ThreadPool pool(1);
    bmpc::Mppi planner(file.model, file.config.planner, pool);
    (void)planner.plan(file.model, obs, {.first_step = true});
  } catch (const bmpc::CheckpointError& e) {
    clear(e);
  } catch (const bmpc::ConfigError&) {
    // a valid file whose planner settings this process cannot run (e.g. no policy slots left)
  }
  try {
    bmpc::load_training_checkpoint(a, *reader);
  } catch (const bmpc::CheckpointError& e) {
    return clear(e);
  }
  // Accepted: the agent must work. Errors it reports (say, no episode long enough to
  // sample from) are fine; crashes and other exceptions are not.
  try {
    if (!a.act(obs, {.policy = bmpc::ActingPolicy::planner, .first_step = true, .noise = bmpc::Noise::none}).action.allFinite()) __builtin_trap();
    if (!a.act(obs, {.policy = bmpc::ActingPolicy::network, .first_step = true}).action.allFinite()) __builtin_trap();
    if (a.buffer().num_episodes() > 0) a.update();
  } catch (const bmpc::Error&) {
  }
}

// Makes the envelope valid (magic, version, sizes, payload length, checksum) so that
// mutations reach the section table and the checks of the contents.
std::vector<char> with_valid_envelope(std::vector<char> bytes) {
  constexpr std::size_t payload_at = kPayloadAt;
  const auto h = fuzz::header();
  const std::uint32_t words[] = {bmpc::io::checkpoint_version, bmpc::io::byte_order_mark,
                                 static_cast<std::uint32_t>(h.kind), h.scalar_bytes,
                                 static_cast<std::uint32_t>(h.dims.size())};
  std::memcpy(bytes.data(), bmpc::io::checkpoint_magic, 8);
  std::memcpy(bytes.data() + 8, words, sizeof(words));
  std::memcpy(bytes.data() + 8 + sizeof(words), h.dims.data(), 4 * bmpc::Dims::field_count);
  const std::uint64_t size = bytes.size() - payload_at - 8;
  std::memcpy(bytes.data() + payload_at - 8, &size, 8);
  const std::uint64_t sum = bmpc::io::fnv1a(std::string_view(bytes.data() + payload_at, size));
  std::memcpy(bytes.data() + bytes.size() - 8, &sum, 8);
  return bytes;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  std::vector<char> bytes(reinterpret_cast<const char*>(data), reinterpret_cast<const char*>(data) + size);
  if (size >= kPayloadAt + 8) load(with_valid_envelope(bytes));
  load(std::move(bytes));
  return 0;
}
