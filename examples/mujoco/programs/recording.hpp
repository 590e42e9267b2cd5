#pragma once
// Video and filmstrips of episodes for bmpc-eval and bmpc-train (docs/video.md), compiled
// once (recording.cpp), not per agent. Without the renderer (no EGL or zlib at configure
// time) a recorder's construction says how to get it.

#include <bmpc/agent/observer.hpp>

#include <filesystem>
#include <memory>
#include <string>

#include "dmc/physics.hpp"
#include "programs/options.hpp"

namespace programs {

// Records episodes of one task: a video of each (begin .. frame .. end), a filmstrip of
// `filmstrip_frames` frames spread over an episode of `episode_steps` agent steps.
class EpisodeRecorder {
 public:
  // Throws std::runtime_error when the programs were built without the renderer, or the
  // renderer cannot start (no EGL device, unknown camera: the message says which).
  EpisodeRecorder(const VideoOptions& options, const dmc::Physics& physics, int sub_steps, int action_repeat,
                  int episode_steps);
  ~EpisodeRecorder();
  // Starts an episode: a video at `video` (without extension; empty: none) and a filmstrip
  // into `filmstrip` (empty: none).
  void begin(const std::filesystem::path& video, const std::filesystem::path& filmstrip);
  // The state after the reset (step 0) or after agent step `step`.
  void frame(const dmc::Physics& physics, long step);
  // Ends the episode (its last frame was given); returns what was written, one per line.
  std::string end();
  bool recording() const noexcept;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// bmpc-train's --video-every: the first evaluation episode of the network policy (of the
// planner when the network is not evaluated) at the evaluations where the step reaches
// a new multiple of `every`, as <run>/videos/step-<step>-<policy>.mp4.
class VideoObserver : public bmpc::TrainerObserver {
 public:
  VideoObserver(const VideoOptions& options, const dmc::Physics& eval_physics, int sub_steps, int action_repeat,
                int episode_steps, std::filesystem::path folder);
  void on_eval_step(const bmpc::RunInfo& run, const bmpc::EvalStep& s) override;

 private:
  EpisodeRecorder recorder_;
  const dmc::Physics& physics_;
  long every_;
  std::filesystem::path folder_;
  long last_recorded_ = -1;
};

}  // namespace programs
