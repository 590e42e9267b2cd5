#include "programs/recording.hpp"

#include <cstdio>
#include <stdexcept>
#include <vector>
#include <unistd.h>

#ifdef BMPC_HAVE_RENDER
#include "render/render.hpp"
#endif

namespace programs {

#ifdef BMPC_HAVE_RENDER

namespace {
// A filmstrip frame: halved from 320 pixels up.
dmc::render::Image thumbnail(const dmc::render::Image& frame) {
  return dmc::render::downscale(frame, frame.width >= 320 ? 2 : 1);
}
}  // namespace

struct EpisodeRecorder::Impl {
  Impl(const VideoOptions& o, const dmc::Physics& physics, int sub_steps, int action_repeat, int episode_steps)
      : options(o),
        renderer(physics, {.width = o.width, .height = o.height, .camera = o.camera}),
        fps(o.fps > 0 ? o.fps : dmc::render::frames_per_second(physics, sub_steps, action_repeat)),
        episode_steps(episode_steps) {
    if (o.format != "mp4" && o.format != "png") throw std::runtime_error("video format '" + o.format + "': mp4 or png");
    if (o.filmstrip_frames < 2) throw std::runtime_error("a filmstrip needs at least 2 frames");
  }
  VideoOptions options;
  dmc::render::Renderer renderer;
  double fps;
  int episode_steps;
  std::unique_ptr<dmc::render::VideoWriter> video;
  std::filesystem::path strip_path;
  std::vector<dmc::render::Image> strip;
  int next_strip = 0;  // index of the next filmstrip frame
  const dmc::render::Image* last = nullptr;  // the renderer's latest frame (valid until its next render)
};

EpisodeRecorder::EpisodeRecorder(const VideoOptions& options, const dmc::Physics& physics, int sub_steps,
                                 int action_repeat, int episode_steps)
    : impl_(std::make_unique<Impl>(options, physics, sub_steps, action_repeat, episode_steps)) {}

EpisodeRecorder::~EpisodeRecorder() = default;

bool EpisodeRecorder::recording() const noexcept { return impl_->video != nullptr || !impl_->strip_path.empty(); }

void EpisodeRecorder::begin(const std::filesystem::path& video, const std::filesystem::path& filmstrip) {
  Impl& r = *impl_;
  r.video.reset();
  if (!video.empty()) {
    if (video.has_parent_path()) std::filesystem::create_directories(video.parent_path());
    r.video = std::make_unique<dmc::render::VideoWriter>(
        video, r.renderer.width(), r.renderer.height(), r.fps,
        r.options.format == "png" ? dmc::render::VideoFormat::png : dmc::render::VideoFormat::mp4);
  }
  r.strip_path = filmstrip;
  r.strip.clear();
  r.next_strip = 0;
  r.last = nullptr;
}

void EpisodeRecorder::frame(const dmc::Physics& physics, long step) {
  Impl& r = *impl_;
  if (!recording()) return;
  const dmc::render::Image& image = r.renderer.render(physics);
  if (r.video) r.video->add(image);
  if (r.strip_path.empty()) return;
  // Frame i of n at step round(i · episode_steps / (n − 1)); the last one also at an early end.
  const int n = r.options.filmstrip_frames;
  const long due = (static_cast<long>(r.next_strip) * r.episode_steps + (n - 1) / 2) / (n - 1);
  if (r.next_strip < n && step >= due) {
    r.strip.push_back(thumbnail(image));
    ++r.next_strip;
  }
  r.last = &image;
}

std::string EpisodeRecorder::end() {
  Impl& r = *impl_;
  std::string written;
  if (r.video) {
    written += r.video->finish().string() + "\n";
    r.video.reset();
  }
  if (!r.strip_path.empty()) {
    if (r.next_strip < r.options.filmstrip_frames && r.last != nullptr) {
      r.strip.push_back(thumbnail(*r.last));  // ended early
    }
    if (r.strip_path.has_parent_path()) std::filesystem::create_directories(r.strip_path.parent_path());
    dmc::render::write_png(dmc::render::filmstrip(r.strip), r.strip_path);
    written += r.strip_path.string() + "\n";
    r.strip_path.clear();
    r.strip.clear();
  }
  return written;
}

#else  // built without the renderer

struct EpisodeRecorder::Impl {};

EpisodeRecorder::EpisodeRecorder(const VideoOptions&, const dmc::Physics&, int, int, int) {
  throw std::runtime_error(
      "this program was built without video: configure with EGL and zlib present (Debian: apt-get install "
      "libegl-dev libgl-dev libegl-mesa0 libgl1-mesa-dri zlib1g-dev), and ffmpeg for MP4");
}
EpisodeRecorder::~EpisodeRecorder() = default;
bool EpisodeRecorder::recording() const noexcept { return false; }
void EpisodeRecorder::begin(const std::filesystem::path&, const std::filesystem::path&) {}
void EpisodeRecorder::frame(const dmc::Physics&, long) {}
std::string EpisodeRecorder::end() { return {}; }

#endif

VideoObserver::VideoObserver(const VideoOptions& options, const dmc::Physics& eval_physics, int sub_steps,
                             int action_repeat, int episode_steps, std::filesystem::path folder)
    : recorder_(options, eval_physics, sub_steps, action_repeat, episode_steps),
      physics_(eval_physics),
      every_(options.every),
      folder_(std::move(folder)) {}

void VideoObserver::on_eval_step(const bmpc::RunInfo& run, const bmpc::EvalStep& s) {
  const bmpc::ActingPolicy recorded =
      run.config.eval_network_policy ? bmpc::ActingPolicy::network : bmpc::ActingPolicy::planner;
  if (s.policy != recorded || s.episode != 0) return;
  const long step = static_cast<long>(run.state.step);
  if (s.step == 0) {
    if (last_recorded_ >= 0 && step / every_ == last_recorded_ / every_) return;
    char name[64];
    std::snprintf(name, sizeof(name), "step-%09ld-%s", step, recorded == bmpc::ActingPolicy::network ? "network" : "mpc");
    recorder_.begin(folder_ / name, {});
    last_recorded_ = step;
  }
  if (!recorder_.recording()) return;
  recorder_.frame(physics_, s.step);
  if (s.last) {
    const std::string written = recorder_.end();
    // Printed where the progress line is (stdout), below it on a terminal.
    std::printf("%svideo: %s", isatty(fileno(stdout)) != 0 ? "\n" : "", written.c_str());
  }
}

}  // namespace programs
