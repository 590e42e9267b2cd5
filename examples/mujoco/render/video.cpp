// Videos: raw frames piped to ffmpeg (libx264), or PNG frames in a folder.

#include <fcntl.h>
#include <pthread.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <system_error>
#include <utility>
#include <vector>

#include "render/render.hpp"

namespace dmc::render {

namespace {

// The first executable regular file `name` in PATH's folders, or "".
std::string find_on_path(const char* name) {
  const char* env = std::getenv("PATH");
  const std::string path = env != nullptr ? env : "/usr/local/bin:/usr/bin:/bin";
  std::size_t start = 0;
  while (start <= path.size()) {
    std::size_t end = path.find(':', start);
    if (end == std::string::npos) end = path.size();
    const std::string dir = end > start ? path.substr(start, end - start) : ".";
    const std::string candidate = dir + "/" + name;
    struct stat info {};
    if (::stat(candidate.c_str(), &info) == 0 && S_ISREG(info.st_mode) && ::access(candidate.c_str(), X_OK) == 0) {
      return candidate;
    }
    start = end + 1;
  }
  return {};
}

std::string size_text(int width, int height) { return std::to_string(width) + "x" + std::to_string(height); }

// Writes all of `data` to the pipe. SIGPIPE is blocked on this thread while writing, and
// one it raised is taken back, so a dead reader is the error EPIPE, not a killed process;
// the process's own SIGPIPE handling is left as it is. Returns 0 or the errno.
int write_all(int fd, const unsigned char* data, std::size_t size) {
  sigset_t pipe_set, old;
  sigemptyset(&pipe_set);
  sigaddset(&pipe_set, SIGPIPE);
  pthread_sigmask(SIG_BLOCK, &pipe_set, &old);
  sigset_t pending;
  sigpending(&pending);
  const bool was_pending = sigismember(&pending, SIGPIPE) == 1;
  int error = 0;
  while (size > 0) {
    const ssize_t n = ::write(fd, data, size);
    if (n < 0) {
      if (errno == EINTR) continue;
      error = errno;
      break;
    }
    data += n;
    size -= static_cast<std::size_t>(n);
  }
  if (error == EPIPE && !was_pending) {
    const timespec zero{0, 0};
    while (sigtimedwait(&pipe_set, nullptr, &zero) < 0 && errno == EINTR) {
    }
  }
  pthread_sigmask(SIG_SETMASK, &old, nullptr);
  return error;
}

// ffmpeg's messages: the temporary file's content, trimmed (its last 4 KiB at most).
std::string read_messages(int fd) {
  std::string text;
  if (fd < 0 || ::lseek(fd, 0, SEEK_SET) < 0) return text;
  char buffer[4096];
  for (ssize_t n; (n = ::read(fd, buffer, sizeof buffer)) != 0;) {
    if (n < 0) {
      if (errno == EINTR) continue;
      break;
    }
    text.append(buffer, static_cast<std::size_t>(n));
  }
  while (!text.empty() && (text.back() == '\n' || text.back() == '\r' || text.back() == ' ')) text.pop_back();
  if (text.size() > 4096) text = "..." + text.substr(text.size() - 4096);
  return text.empty() ? std::string("(no message)") : text;
}

bool is_frame_file(const std::string& name) {
  // frame_NNNNNN.png
  if (name.size() != 16 || name.compare(0, 6, "frame_") != 0 || name.compare(12, 4, ".png") != 0) return false;
  for (int i = 6; i < 12; ++i) {
    if (name[i] < '0' || name[i] > '9') return false;
  }
  return true;
}

std::filesystem::path frame_path(const std::filesystem::path& dir, int index) {
  char name[32];
  std::snprintf(name, sizeof name, "frame_%06d.png", index);
  return dir / name;
}

std::atomic<bool> fallback_said{false};

}  // namespace

bool ffmpeg_available() { return !find_on_path("ffmpeg").empty(); }

VideoWriter::VideoWriter(std::filesystem::path path_without_extension, int width, int height, double fps,
                         VideoFormat format)
    : base_(std::move(path_without_extension)), width_(width), height_(height), format_(format) {
  if (base_.empty()) throw RenderError("VideoWriter: the path is empty");
  if (width <= 0 || height <= 0) {
    throw RenderError("video " + base_.string() + ": the size " + size_text(width, height) + " is not positive");
  }
  if (!std::isfinite(fps) || fps <= 0) {
    throw RenderError("video " + base_.string() + ": frames per second must be positive, not " + std::to_string(fps));
  }
  // Checked whether or not ffmpeg is here, so that a size works on every machine or none.
  if (format == VideoFormat::mp4 && (width % 2 != 0 || height % 2 != 0)) {
    throw RenderError("video " + base_.string() + ".mp4: the size " + size_text(width, height) +
                      " is odd; libx264 with yuv420p needs an even width and height");
  }
  std::string ffmpeg;
  if (format_ == VideoFormat::mp4) {
    ffmpeg = find_on_path("ffmpeg");
    if (ffmpeg.empty()) {
      format_ = VideoFormat::png;
      if (!fallback_said.exchange(true)) {
        std::fprintf(stderr, "ffmpeg not found: writing PNG frames into %s (install ffmpeg for MP4)\n",
                     base_.c_str());
      }
    }
  }
  std::error_code ec;
  if (format_ == VideoFormat::png) {
    output_ = base_;
    std::filesystem::create_directories(output_, ec);
    if (ec || !std::filesystem::is_directory(output_)) {
      throw RenderError("video " + output_.string() + ": cannot make the folder: " +
                        (ec ? ec.message() : std::string("a file of that name exists")));
    }
    // The folder then holds this video's frames only.
    for (const auto& entry : std::filesystem::directory_iterator(output_, ec)) {
      if (entry.is_regular_file() && is_frame_file(entry.path().filename().string())) {
        std::filesystem::remove(entry.path(), ec);
      }
    }
    return;
  }

  output_ = base_.string() + ".mp4";
  // Encoded under a temporary name and renamed at finish(): a file of the final name is
  // a finished video (and an earlier one stays until the new one is complete).
  partial_ = output_.string() + ".part";
  if (output_.has_parent_path()) std::filesystem::create_directories(output_.parent_path(), ec);
  // ffmpeg's messages go to an unlinked temporary file: nothing to drain while frames
  // are written, nothing left behind.
  std::string messages = (std::filesystem::temp_directory_path(ec) / "bmpc-ffmpeg-XXXXXX").string();
  stderr_fd_ = ::mkostemp(messages.data(), O_CLOEXEC);
  if (stderr_fd_ < 0) throw RenderError("video " + output_.string() + ": cannot make a temporary file for ffmpeg's messages: " + std::strerror(errno));
  ::unlink(messages.c_str());
  // Close-on-exec: another writer's ffmpeg must not hold this pipe open (it would never
  // see the end of its input).
  int pipe_fds[2];
  if (::pipe2(pipe_fds, O_CLOEXEC) != 0) {
    const int error = errno;
    ::close(stderr_fd_);
    stderr_fd_ = -1;
    throw RenderError("video " + output_.string() + ": cannot make a pipe to ffmpeg: " + std::strerror(error));
  }
  // 9 significant digits: a rate such as 1 / (0.0025 × 10 × 2) reaches ffmpeg as "20".
  char fps_text[32];
  const auto [fps_end, fps_error] =
      std::to_chars(fps_text, fps_text + sizeof fps_text - 1, fps, std::chars_format::general, 9);
  *fps_end = '\0';
  const std::vector<std::string> args = {ffmpeg, "-hide_banner", "-nostats", "-loglevel", "error", "-y",
                                         "-f", "rawvideo", "-pix_fmt", "rgb24", "-s", size_text(width, height),
                                         "-r", fps_text, "-i", "-", "-an", "-c:v", "libx264", "-pix_fmt",
                                         "yuv420p", "-f", "mp4", partial_.string()};
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = ::fork();
  if (pid == 0) {
    // The child: only async-signal-safe calls until exec. Its own process group, so that
    // a terminal's Ctrl-C reaches the program (which finishes the video), not ffmpeg.
    ::setpgid(0, 0);
    ::dup2(pipe_fds[0], STDIN_FILENO);
    ::dup2(stderr_fd_, STDOUT_FILENO);
    ::dup2(stderr_fd_, STDERR_FILENO);
    ::execvp(argv[0], argv.data());
    const char message[] = "cannot run ffmpeg\n";
    [[maybe_unused]] const ssize_t ignored = ::write(STDERR_FILENO, message, sizeof message - 1);
    ::_exit(127);
  }
  const int fork_error = errno;
  ::close(pipe_fds[0]);
  if (pid < 0) {
    ::close(pipe_fds[1]);
    ::close(stderr_fd_);
    stderr_fd_ = -1;
    throw RenderError("video " + output_.string() + ": cannot start ffmpeg: " + std::strerror(fork_error));
  }
  pid_ = pid;
  stdin_fd_ = pipe_fds[1];
}

VideoWriter::~VideoWriter() {
  if (finished_) return;
  try {
    finish();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "warning: %s\n", e.what());
  }
}

void VideoWriter::add(const Image& frame) {
  if (finished_) throw RenderError("video " + output_.string() + ": add() after finish()");
  if (frame.width != width_ || frame.height != height_ ||
      frame.rgb.size() != 3 * static_cast<std::size_t>(width_) * static_cast<std::size_t>(height_)) {
    throw RenderError("video " + output_.string() + ": frame " + std::to_string(frames_) + " is " +
                      size_text(frame.width, frame.height) + ", the video is " + size_text(width_, height_));
  }
  if (format_ == VideoFormat::png) {
    write_png(frame, frame_path(output_, frames_));
    ++frames_;
    return;
  }
  if (const int error = write_all(stdin_fd_, frame.rgb.data(), frame.rgb.size()); error != 0) {
    fail(std::string("ffmpeg stopped reading frames (") + std::strerror(error) + ")");
  }
  ++frames_;
}

// Ends ffmpeg (it sees the end of its input), records the failure and throws it.
void VideoWriter::fail(const std::string& what) {
  finish_process();
  std::remove(partial_.c_str());
  error_ = "video " + output_.string() + ": " + what + "; ffmpeg: " +
           (process_error_.empty() ? std::string("exited with status 0") : process_error_);
  throw RenderError(error_);
}

void VideoWriter::finish_process() {
  finished_ = true;
  if (stdin_fd_ >= 0) {
    ::close(stdin_fd_);
    stdin_fd_ = -1;
  }
  int status = 0;
  if (pid_ > 0) {
    while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
    pid_ = -1;
  }
  if (WIFEXITED(status) && WEXITSTATUS(status) == 0) {
    process_error_.clear();
  } else {
    process_error_ = (WIFSIGNALED(status) ? "killed by signal " + std::to_string(WTERMSIG(status))
                                          : "exit status " + std::to_string(WEXITSTATUS(status))) +
                     ": " + read_messages(stderr_fd_);
  }
  if (stderr_fd_ >= 0) {
    ::close(stderr_fd_);
    stderr_fd_ = -1;
  }
  if (!process_error_.empty()) std::remove(partial_.c_str());
}

std::filesystem::path VideoWriter::finish() {
  if (finished_) {
    if (!error_.empty()) throw RenderError(error_);
    return output_;
  }
  if (format_ == VideoFormat::png) {
    finished_ = true;
    return output_;
  }
  finish_process();
  if (!process_error_.empty()) {
    error_ = "video " + output_.string() + ": ffmpeg failed (" + process_error_ + ")";
    throw RenderError(error_);
  }
  std::error_code ec;
  std::filesystem::rename(partial_, output_, ec);
  if (ec) {
    std::remove(partial_.c_str());
    error_ = "video " + output_.string() + ": cannot rename " + partial_.string() + " to it: " + ec.message();
    throw RenderError(error_);
  }
  return output_;
}

double frames_per_second(const Physics& physics, int sub_steps, int action_repeat) {
  const double timestep = physics.model()->opt.timestep;
  if (sub_steps < 1 || action_repeat < 1 || !(timestep > 0)) {
    throw RenderError("frames_per_second: sub_steps (" + std::to_string(sub_steps) + ") and action_repeat (" +
                      std::to_string(action_repeat) + ") must be at least 1 and the timestep (" +
                      std::to_string(timestep) + ") positive");
  }
  return 1.0 / (timestep * sub_steps * action_repeat);
}

}  // namespace dmc::render
