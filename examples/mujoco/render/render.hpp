#pragma once
// Headless rendering of the MuJoCo tasks (docs/video.md): frames from a model's camera
// through EGL on Mesa's surfaceless platform (no X, no GPU), PNG files, and videos
// piped to ffmpeg (PNG frames when ffmpeg is missing).

#include <mujoco/mujoco.h>

#include <array>
#include <filesystem>
#include <stdexcept>
#include <string>
#include <sys/types.h>
#include <vector>

#include "dmc/physics.hpp"

namespace dmc::render {

// No EGL display or context, an unknown camera, a size out of range, a file that cannot
// be written, ffmpeg failing: the message says which and what to do.
class RenderError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// An RGB image, 3 bytes per pixel, rows top to bottom.
struct Image {
  int width = 0, height = 0;
  std::vector<unsigned char> rgb;

  // The 3 bytes of pixel (x, y), y = 0 the top row; not bounds-checked.
  unsigned char* pixel(int x, int y) { return rgb.data() + 3 * (static_cast<std::size_t>(y) * width + x); }
  const unsigned char* pixel(int x, int y) const {
    return rgb.data() + 3 * (static_cast<std::size_t>(y) * width + x);
  }
};

// Writes `image` as an 8-bit RGB PNG (zlib-compressed, filter type 0 on every row).
// The file is written beside `path` under a temporary name and renamed over it, so a
// process killed while writing never leaves a half file. Throws RenderError naming the
// path when it cannot be written.
void write_png(const Image& image, const std::filesystem::path& path);

struct RenderOptions {
  int width = 480;
  int height = 480;
  // A camera name of the model; "" = the model's camera 0 if it has one, else the free
  // camera; "free" = the free camera (looking at the model's centre from its extent).
  std::string camera;
};

// Renders one model from one camera into an offscreen buffer of the chosen size.
// Renderers share one EGL context per process; each call makes it current on the
// calling thread and releases it afterwards, so renderers may be used from any thread,
// one at a time (calls are serialised by a lock).
class Renderer {
 public:
  // Makes (once per process, lazily, on the calling thread) the headless EGL context and
  // this model's MuJoCo render context. Throws RenderError when EGL has no display, when
  // the camera name is unknown (the message lists the model's cameras), when width or
  // height is not in [16, 4096].
  Renderer(const Physics& physics, const RenderOptions& options);
  // Frees the scene and the render context.
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Renders the physics' current state (as left by mj_forward or a step) from the chosen
  // camera. `physics` must hold the model the renderer was made for (or one of the same
  // file); the image stays valid until the next render.
  const Image& render(const Physics& physics);
  // The same view in flat colours that encode the object drawn at each pixel (no
  // lighting, textures or background), for tests of what a camera sees: see geom_at.
  const Image& render_segmentation(const Physics& physics);
  // After render_segmentation: the model geom drawn at pixel (x, y), -1 for none. At
  // edges multisampling blends two ids, which may read as -1 or as another geom.
  int geom_at(int x, int y) const;

  int width() const noexcept { return width_; }
  int height() const noexcept { return height_; }
  // The camera used: its model index, or -1 for the free camera.
  int camera_id() const noexcept { return camera_id_; }

 private:
  int width_ = 0, height_ = 0;
  int camera_id_ = -1;
  bool segmented_ = false;  // the last render was render_segmentation's
  // Sizes of the model the context was made from: render() checks them.
  int ngeom_ = 0, nmesh_ = 0, ntex_ = 0, ncam_ = 0;
  mjvScene scene_{};
  mjrContext context_{};
  mjvOption option_{};
  mjvCamera camera_{};
  mjvPerturb perturb_{};
  Image frame_;
  std::vector<unsigned char> rows_;  // mjr_readPixels' bottom-up rows

  const Image& draw(const Physics& physics, bool segmentation);
};

// Frames side by side with a gap of `gap` pixels of `background` colour between them.
// All frames must have the same size (RenderError otherwise, and for no frames).
Image filmstrip(const std::vector<Image>& frames, int gap = 4,
                const std::array<unsigned char, 3>& background = {255, 255, 255});

// Downscales by an integer factor with a box filter (the mean of each factor × factor
// block, rounded), for filmstrips of small frames; columns and rows that do not fill a
// block are dropped. Throws RenderError when factor < 1 or larger than the image.
Image downscale(const Image& image, int factor);

// Whether an executable `ffmpeg` is on PATH.
bool ffmpeg_available();

enum class VideoFormat { mp4, png };

// A video of equally sized frames. mp4 with ffmpeg on PATH: raw rgb24 frames are piped
// to `ffmpeg -f rawvideo -pix_fmt rgb24 -s WxH -r FPS -i - -c:v libx264 -pix_fmt yuv420p`
// writing <path>.mp4, started with fork/execvp (no shell: any path works). png, or mp4
// when ffmpeg is missing (said once per process on stderr): the frames are written as
// <path>/frame_000000.png, frame_000001.png, ... (frame files of an earlier recording in
// that folder are removed first).
class VideoWriter {
 public:
  // Throws RenderError for sizes not positive, an fps not positive, odd sizes for mp4
  // (libx264 with yuv420p needs even ones), a folder that cannot be made, or ffmpeg not
  // starting.
  VideoWriter(std::filesystem::path path_without_extension, int width, int height, double fps, VideoFormat format);
  // Finishes without throwing (a failure is printed on stderr).
  ~VideoWriter();
  VideoWriter(const VideoWriter&) = delete;
  VideoWriter& operator=(const VideoWriter&) = delete;

  // Appends a frame; its size must match (RenderError). A dead ffmpeg is a RenderError
  // with its message, not a SIGPIPE.
  void add(const Image& frame);
  // Closes the pipe and waits for ffmpeg; throws RenderError with ffmpeg's message when it
  // failed. Returns the file or folder written. Idempotent (a failure throws again).
  std::filesystem::path finish();

  int frames() const noexcept { return frames_; }
  // The format actually written: png after a fallback.
  VideoFormat format() const noexcept { return format_; }

 private:
  void fail(const std::string& what);
  void finish_process();  // closes the pipe, waits for ffmpeg, sets process_error_

  std::filesystem::path base_, output_, partial_;
  int width_ = 0, height_ = 0;
  VideoFormat format_ = VideoFormat::mp4;
  int frames_ = 0;
  bool finished_ = false;
  std::string error_;          // the failure finish() reports again
  std::string process_error_;  // how ffmpeg ended, when not with status 0
  pid_t pid_ = -1;             // ffmpeg
  int stdin_fd_ = -1;          // the pipe to ffmpeg's standard input
  int stderr_fd_ = -1;         // an unlinked temporary file holding ffmpeg's messages
};

// Frames per second of a task's video with one frame per agent step:
// 1 / (timestep × sub_steps × action_repeat).
double frames_per_second(const Physics& physics, int sub_steps, int action_repeat);

}  // namespace dmc::render
