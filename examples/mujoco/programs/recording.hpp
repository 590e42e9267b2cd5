#pragma once
// Video and filmstrips of episodes for bmpc-eval and bmpc-train (docs/video.md), compiled
// once (recording.cpp), not per agent. Without the renderer (no EGL or zlib at configure
// time) a recorder's construction says how to get it.

#include <bmpc/agent/observer.hpp>

#include <filesystem>
#include <memory>
#include <string>

#include "dmc/physics.hpp"

namespace programs {

struct VideoOptions {
  std::filesystem::path dir;  // bmpc-eval: a video per episode here; empty: none
  std::string camera;         // a camera of the model; "": its first, "free": the free camera
  int width = 480, height = 480;
  double fps = 0;             // 0: one frame per agent step at the task's rate
  std::string format = "mp4";  // mp4 (PNG frames when ffmpeg is missing) or png
  std::filesystem::path filmstrip;  // bmpc-eval: a filmstrip PNG of the first episode per policy
  int filmstrip_frames = 6;
  long every = 0;             // bmpc-train: record one evaluation episode every this many steps
  bool any() const { return !dir.empty() || !filmstrip.empty() || every > 0; }
};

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
