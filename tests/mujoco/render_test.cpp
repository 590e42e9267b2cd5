// Headless rendering of the tasks: frames are not blank, follow the state, repeat
// exactly and frame their system; PNG files decode to the same bytes; videos have their
// frames (ffprobe) or fall back to PNG frames; the errors say what is wrong.

#include <catch2/catch.hpp>

#include <unistd.h>
#include <zlib.h>

#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>
#include <string>
#include <vector>

#include "dmc/control_env.hpp"
#include "render/render.hpp"

namespace {

namespace fs = std::filesystem;
using dmc::render::Image;
using dmc::render::RenderError;
using dmc::render::Renderer;
using dmc::render::VideoFormat;
using dmc::render::VideoWriter;

// The process's folder of test files, removed when the process ends.
struct ProcessDir {
  fs::path path = fs::temp_directory_path() / ("bmpc_render_test_" + std::to_string(::getpid()));
  ~ProcessDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

// A fresh folder for one test case.
fs::path fresh_dir(const std::string& name) {
  static ProcessDir process;
  const fs::path dir = process.path / name;
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

std::size_t distinct_colours(const Image& image) {
  std::set<std::uint32_t> colours;
  for (std::size_t i = 0; i < image.rgb.size(); i += 3) {
    colours.insert(image.rgb[i] | (image.rgb[i + 1] << 8) | (image.rgb[i + 2] << 16));
  }
  return colours.size();
}

// Mean column of the pixels that differ between two frames (by more than 24 in the sum
// of the channels), -1 when none differ.
double changed_centroid_x(const Image& a, const Image& b) {
  double sum = 0;
  long count = 0;
  for (int y = 0; y < a.height; ++y) {
    for (int x = 0; x < a.width; ++x) {
      const unsigned char *p = a.pixel(x, y), *q = b.pixel(x, y);
      if (std::abs(p[0] - q[0]) + std::abs(p[1] - q[1]) + std::abs(p[2] - q[2]) > 24) {
        sum += x;
        ++count;
      }
    }
  }
  return count > 0 ? sum / count : -1.0;
}

Image test_image(int width, int height) {
  Image image;
  image.width = width;
  image.height = height;
  image.rgb.resize(3 * static_cast<std::size_t>(width) * height);
  std::uint32_t state = 12345;
  for (auto& byte : image.rgb) {
    state = state * 1664525u + 1013904223u;
    byte = static_cast<unsigned char>(state >> 24);
  }
  return image;
}

std::uint32_t read_u32(const std::string& s, std::size_t at) {
  return (std::uint32_t(static_cast<unsigned char>(s[at])) << 24) |
         (std::uint32_t(static_cast<unsigned char>(s[at + 1])) << 16) |
         (std::uint32_t(static_cast<unsigned char>(s[at + 2])) << 8) | std::uint32_t(static_cast<unsigned char>(s[at + 3]));
}

std::string read_file(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

// A PNG's chunks checked (CRC) and its IDAT inflated: the image, or a failed CHECK.
Image decode_png(const fs::path& path) {
  const std::string file = read_file(path);
  REQUIRE(file.size() > 8);
  CHECK(file.compare(0, 8, std::string("\x89PNG\r\n\x1a\n", 8)) == 0);
  Image out;
  std::string idat;
  std::vector<std::string> types;
  for (std::size_t at = 8; at + 12 <= file.size();) {
    const std::uint32_t length = read_u32(file, at);
    REQUIRE(at + 12 + length <= file.size());
    const std::string type = file.substr(at + 4, 4);
    types.push_back(type);
    const auto crc = crc32(0L, reinterpret_cast<const Bytef*>(file.data() + at + 4), length + 4);
    CHECK(read_u32(file, at + 8 + length) == static_cast<std::uint32_t>(crc));
    const std::string data = file.substr(at + 8, length);
    if (type == "IHDR") {
      REQUIRE(length == 13);
      out.width = static_cast<int>(read_u32(data, 0));
      out.height = static_cast<int>(read_u32(data, 4));
      CHECK(data.substr(8) == std::string("\x08\x02\x00\x00\x00", 5));  // 8 bits, RGB, deflate, filter 0, no interlace
    } else if (type == "IDAT") {
      idat += data;
    }
    at += 12 + length;
  }
  REQUIRE(types.size() >= 3);
  CHECK(types.front() == "IHDR");
  CHECK(types.back() == "IEND");
  const std::size_t row = 3 * static_cast<std::size_t>(out.width);
  std::vector<unsigned char> raw((row + 1) * static_cast<std::size_t>(out.height));
  uLongf raw_size = static_cast<uLongf>(raw.size());
  REQUIRE(uncompress(raw.data(), &raw_size, reinterpret_cast<const Bytef*>(idat.data()),
                     static_cast<uLong>(idat.size())) == Z_OK);
  REQUIRE(raw_size == raw.size());
  out.rgb.resize(row * out.height);
  for (int y = 0; y < out.height; ++y) {
    CHECK(raw[y * (row + 1)] == 0);  // filter type 0
    std::copy_n(&raw[y * (row + 1) + 1], row, &out.rgb[y * row]);
  }
  return out;
}

// Runs a command through the shell; its standard output, trimmed.
std::string run(const std::string& command) {
  std::string out;
  if (FILE* pipe = ::popen(command.c_str(), "r")) {
    char buffer[512];
    while (std::fgets(buffer, sizeof buffer, pipe) != nullptr) out += buffer;
    ::pclose(pipe);
  }
  while (!out.empty() && (out.back() == '\n' || out.back() == ' ')) out.pop_back();
  return out;
}

bool ffprobe_available() { return run("command -v ffprobe") != ""; }

// A few different frames of cartpole at the given size.
std::vector<Image> cartpole_frames(int n, int width, int height) {
  auto task = dmc::make_task("cartpole-swingup");
  dmc::Physics& physics = task->physics();
  Renderer renderer(physics, {width, height, ""});
  std::vector<Image> frames;
  for (int i = 0; i < n; ++i) {
    physics.data()->qpos[physics.qpos_of("slider")] = -1.5 + 3.0 * i / std::max(1, n - 1);
    physics.forward();
    frames.push_back(renderer.render(physics));
  }
  return frames;
}

}  // namespace

TEST_CASE("cartpole renders headless at 480x480: frames are not blank") {
  auto task = dmc::make_task("cartpole-swingup");
  dmc::Physics& physics = task->physics();
  Renderer renderer(physics, {});
  CHECK(renderer.width() == 480);
  CHECK(renderer.height() == 480);
  CHECK(renderer.camera_id() == 0);  // the model's camera 0 by default
  bmpc::Rng rng(3);
  task->initialize_episode(rng);
  physics.forward();
  for (int frame = 0; frame < 3; ++frame) {
    INFO("frame " << frame);
    physics.data()->ctrl[0] = 0.8;
    physics.step(5);
    const Image& image = renderer.render(physics);
    REQUIRE(image.width == 480);
    REQUIRE(image.height == 480);
    REQUIRE(image.rgb.size() == 480u * 480u * 3u);
    const auto [lo, hi] = std::minmax_element(image.rgb.begin(), image.rgb.end());
    CHECK(int(*hi) - int(*lo) > 100);
    CHECK(distinct_colours(image) > 200);
  }
}

TEST_CASE("the cart's image moves the way the cart moves") {
  auto task = dmc::make_task("cartpole-swingup");
  dmc::Physics& physics = task->physics();
  Renderer renderer(physics, {});
  const int slider = physics.qpos_of("slider");
  auto frame_at = [&](double x) {
    physics.data()->qpos[slider] = x;
    physics.forward();
    return renderer.render(physics);  // a copy
  };
  const Image centre = frame_at(0.0), left = frame_at(-1.0), right = frame_at(1.0);
  // Against the centred cart, the changed pixels are the cart at 0 and at ±1 m: their
  // mean lies half-way, on the side the cart went. The side camera sees world +x as
  // image right; 1 m is about 100 pixels at 5.5 m with a 45° field of view.
  const double to_left = changed_centroid_x(centre, left), to_right = changed_centroid_x(centre, right);
  INFO("changed-pixel centroids: cart at -1 m " << to_left << ", at +1 m " << to_right);
  REQUIRE(to_left >= 0);
  REQUIRE(to_right >= 0);
  CHECK(to_left < 240 - 25);
  CHECK(to_right > 240 + 25);
  // The cart's own pixels (segmentation), at each end of the rail.
  Renderer ids(physics, {480, 480, ""});
  const int cart = physics.geom("cart");
  auto cart_column = [&](double x) {
    physics.data()->qpos[slider] = x;
    physics.forward();
    ids.render_segmentation(physics);
    double sum = 0;
    long count = 0;
    for (int v = 0; v < 480; ++v) {
      for (int u = 0; u < 480; ++u) {
        if (ids.geom_at(u, v) == cart) {
          sum += u;
          ++count;
        }
      }
    }
    return count > 100 ? sum / count : -1.0;
  };
  const double at_left = cart_column(-1.8), at_middle = cart_column(0.0), at_right = cart_column(1.8);
  INFO("cart columns: " << at_left << ", " << at_middle << ", " << at_right);
  CHECK(at_left > 0);
  CHECK(at_left < at_middle - 150);
  CHECK(at_middle == Approx(240).margin(3));
  CHECK(at_right > at_middle + 150);
  CHECK(at_right < 479);
}

TEST_CASE("the same state renders the same image, with another renderer used in between") {
  auto task = dmc::make_task("cartpole-swingup");
  auto other = dmc::make_task("walker-walk");
  dmc::Physics& physics = task->physics();
  bmpc::Rng rng(5);
  task->initialize_episode(rng);
  physics.forward();
  physics.data()->ctrl[0] = -0.5;
  physics.step(20);
  Renderer renderer(physics, {320, 240, ""});
  const Image first = renderer.render(physics);
  Renderer walker(other->physics(), {200, 200, "free"});
  CHECK(walker.camera_id() == -1);
  walker.render(other->physics());
  const Image second = renderer.render(physics);
  CHECK(first.rgb == second.rgb);
  // And a second renderer of the same options gives the same image.
  Renderer again(physics, {320, 240, "side"});
  CHECK(again.render(physics).rgb == first.rgb);
}

TEST_CASE("every task's camera 0 frames its whole system, also after the runners moved") {
  struct Case {
    const char* task;
    double rootx;  // where a runner is moved to (trackcom cameras follow); 0 for the rest
  };
  const Case cases[] = {{"pendulum-swingup", 0}, {"cartpole-swingup", 0}, {"acrobot-swingup", 0},
                        {"reacher-hard", 0},     {"finger-spin", 0},      {"cup-catch", 0},
                        {"cheetah-run", 0},      {"cheetah-run", 6},      {"walker-walk", 0},
                        {"walker-walk", -4},     {"hopper-hop", 0},       {"hopper-hop", 5},
                        {"humanoid-walk", 0},    {"humanoid-walk", 5}};
  const int size = 200;
  for (const Case& c : cases) {
    INFO(c.task << " at rootx " << c.rootx);
    auto task = dmc::make_task(c.task);
    dmc::Physics& physics = task->physics();
    REQUIRE(physics.model()->ncam >= 1);
    bmpc::Rng rng(9);
    task->initialize_episode(rng);
    if (c.rootx != 0) {
      // The humanoid's free joint starts with x; the planar runners have a rootx slide.
      const bool free = physics.model()->jnt_type[0] == mjJNT_FREE;
      physics.data()->qpos[free ? 0 : physics.qpos_of("rootx")] = c.rootx;
    }
    physics.forward();
    Renderer ids(physics, {size, size, ""});
    CHECK(distinct_colours(ids.render(physics)) > 50);
    ids.render_segmentation(physics);
    // The robot: geoms of bodies other than the world, eroded by one pixel (the
    // multisampled edges blend ids).
    auto robot = [&](int u, int v) {
      const int g = ids.geom_at(u, v);
      return g >= 0 && physics.model()->geom_bodyid[g] != 0;
    };
    int lo_u = size, hi_u = -1, lo_v = size, hi_v = -1;
    long count = 0;
    for (int v = 0; v < size; ++v) {
      for (int u = 0; u < size; ++u) {
        if (robot(u, v) && robot(u - 1, v) && robot(u + 1, v) && robot(u, v - 1) && robot(u, v + 1)) {
          lo_u = std::min(lo_u, u);
          hi_u = std::max(hi_u, u);
          lo_v = std::min(lo_v, v);
          hi_v = std::max(hi_v, v);
          ++count;
        }
      }
    }
    INFO("robot pixels " << count << ", columns " << lo_u << ".." << hi_u << ", rows " << lo_v << ".." << hi_v);
    CHECK(count > 40);                                         // visible (thin rods erode to a line)
    CHECK(std::max(hi_u - lo_u, hi_v - lo_v) > size / 8);      // reasonably large
    CHECK(lo_u > 1);                    // and not cut off
    CHECK(hi_u < size - 2);
    CHECK(lo_v > 1);
    CHECK(hi_v < size - 2);
  }
}

TEST_CASE("write_png writes a PNG that decodes to the same bytes") {
  const fs::path dir = fresh_dir("png");
  const Image image = test_image(37, 23);  // odd sizes: rows are not multiples of anything
  const fs::path path = dir / "image.png";
  dmc::render::write_png(image, path);
  const Image back = decode_png(path);
  CHECK(back.width == 37);
  CHECK(back.height == 23);
  CHECK(back.rgb == image.rgb);
  // No temporary file is left beside it.
  CHECK(std::distance(fs::directory_iterator(dir), fs::directory_iterator()) == 1);
  // A rendered frame too, written over the first file.
  const Image frame = cartpole_frames(1, 64, 48).front();
  dmc::render::write_png(frame, path);
  CHECK(decode_png(path).rgb == frame.rgb);
  try {
    dmc::render::write_png(image, dir / "no_such_folder" / "image.png");
    FAIL("no error");
  } catch (const RenderError& e) {
    CHECK_THAT(e.what(), Catch::Contains("no_such_folder/image.png") && Catch::Contains("No such file"));
  }
}

TEST_CASE("filmstrip and downscale") {
  const auto frames = cartpole_frames(3, 32, 20);
  const Image strip = dmc::render::filmstrip(frames, 4, {255, 0, 0});
  CHECK(strip.width == 3 * 32 + 2 * 4);
  CHECK(strip.height == 20);
  CHECK(std::equal(strip.pixel(36, 7), strip.pixel(36, 7) + 3, frames[1].pixel(0, 7)));
  CHECK(std::equal(strip.pixel(32 + 2, 5), strip.pixel(32 + 2, 5) + 3, std::array<unsigned char, 3>{255, 0, 0}.data()));
  Image two;
  two.width = 4;
  two.height = 2;
  two.rgb = {0, 0, 0, 10, 20, 30, 100, 100, 100, 255, 255, 255, 2, 4, 6, 3, 5, 7, 100, 100, 100, 0, 0, 0};
  const Image half = dmc::render::downscale(two, 2);
  CHECK(half.width == 2);
  CHECK(half.height == 1);
  CHECK(half.rgb == std::vector<unsigned char>{4, 7, 11, 114, 114, 114});  // rounded means
  CHECK(dmc::render::downscale(frames[0], 1).rgb == frames[0].rgb);
  CHECK_THROWS_AS(dmc::render::downscale(two, 0), RenderError);
  CHECK_THROWS_AS(dmc::render::downscale(two, 3), RenderError);
  CHECK_THROWS_AS(dmc::render::filmstrip({}), RenderError);
  try {
    dmc::render::filmstrip({frames[0], two});
    FAIL("no error");
  } catch (const RenderError& e) {
    CHECK_THAT(e.what(), Catch::Contains("frame 1 is 4x2, frame 0 is 32x20"));
  }
}

TEST_CASE("an MP4 video has its frames and size (ffprobe)") {
  const fs::path dir = fresh_dir("mp4");
  const int n = 12;
  const auto frames = cartpole_frames(n, 160, 120);
  VideoWriter video(dir / "clip", 160, 120, 50, VideoFormat::mp4);
  for (const Image& f : frames) video.add(f);
  CHECK(video.frames() == n);
  const fs::path written = video.finish();
  CHECK(video.finish() == written);  // idempotent
  if (!dmc::render::ffmpeg_available()) {
    WARN("ffmpeg is not on PATH: checked the PNG fallback instead (install ffmpeg)");
    CHECK(video.format() == VideoFormat::png);
    CHECK(written == dir / "clip");
    CHECK(fs::is_regular_file(dir / "clip" / "frame_000011.png"));
    return;
  }
  CHECK(video.format() == VideoFormat::mp4);
  CHECK(written == dir / "clip.mp4");
  REQUIRE(fs::is_regular_file(written));
  CHECK(!fs::exists(dir / "clip.mp4.part"));
  if (!ffprobe_available()) {
    WARN("ffprobe is not on PATH: the video's frames are not counted (install ffmpeg)");
    return;
  }
  const std::string probe = run("ffprobe -v error -count_frames -select_streams v:0 -show_entries "
                                "stream=nb_read_frames,width,height -of csv=p=0 '" + written.string() + "'");
  CHECK(probe == "160,120,12");
}

TEST_CASE("ffmpeg failing is an error with its message, not a killed process") {
  if (!dmc::render::ffmpeg_available()) {
    WARN("ffmpeg is not on PATH: nothing to test");
    return;
  }
  const fs::path dir = fresh_dir("mp4_error");
  std::ofstream(dir / "a_file") << "not a folder";
  const Image frame = cartpole_frames(1, 64, 64).front();
  std::string message;
  try {
    // ffmpeg cannot open its output (a folder inside a file): it exits after reading the
    // first frames, and the writes that follow meet a closed pipe.
    VideoWriter video(dir / "a_file" / "clip", 64, 64, 25, VideoFormat::mp4);
    for (int i = 0; i < 400; ++i) video.add(frame);
    video.finish();
  } catch (const RenderError& e) {
    message = e.what();
  }
  INFO(message);
  CHECK_THAT(message, Catch::Contains("a_file/clip.mp4") && Catch::Contains("ffmpeg") &&
                          Catch::Contains("Not a directory"));
}

TEST_CASE("a PNG video writes one file per frame and clears an earlier recording's frames") {
  const fs::path dir = fresh_dir("frames");
  fs::create_directories(dir / "clip");
  std::ofstream(dir / "clip" / "frame_000099.png") << "stale";
  std::ofstream(dir / "clip" / "notes.txt") << "kept";
  const auto frames = cartpole_frames(12, 48, 36);
  {
    VideoWriter video(dir / "clip", 48, 36, 50, VideoFormat::png);
    for (const Image& f : frames) video.add(f);
    CHECK(video.format() == VideoFormat::png);
    CHECK(video.frames() == 12);
    CHECK(video.finish() == dir / "clip");
  }
  std::vector<std::string> names;
  for (const auto& entry : fs::directory_iterator(dir / "clip")) names.push_back(entry.path().filename().string());
  std::sort(names.begin(), names.end());
  REQUIRE(names.size() == 13);
  CHECK(names.front() == "frame_000000.png");
  CHECK(names[11] == "frame_000011.png");
  CHECK(names.back() == "notes.txt");
  CHECK(decode_png(dir / "clip" / "frame_000007.png").rgb == frames[7].rgb);
}

TEST_CASE("rendering and video errors say what is wrong") {
  auto task = dmc::make_task("cartpole-swingup");
  const dmc::Physics& physics = task->physics();
  try {
    Renderer renderer(physics, {480, 480, "overhead"});
    FAIL("no error");
  } catch (const RenderError& e) {
    CHECK_THAT(e.what(), Catch::Contains("unknown camera 'overhead'") && Catch::Contains("cartpole.xml") &&
                             Catch::Contains("its cameras: side") && Catch::Contains("free"));
  }
  CHECK_THROWS_WITH(Renderer(physics, {8, 480, ""}), Catch::Contains("8x480") && Catch::Contains("[16, 4096]"));
  CHECK_THROWS_WITH(Renderer(physics, {480, 5000, ""}), Catch::Contains("[16, 4096]"));
  Renderer renderer(physics, {64, 64, ""});
  CHECK_THROWS_WITH(renderer.geom_at(0, 0), Catch::Contains("render_segmentation"));
  renderer.render_segmentation(physics);
  CHECK(renderer.geom_at(32, 32) == physics.geom("cart"));
  renderer.render(physics);  // a colour frame again: its colours are not ids
  CHECK_THROWS_AS(renderer.geom_at(32, 32), RenderError);
  auto other = dmc::make_task("walker-walk");
  CHECK_THROWS_WITH(renderer.render(other->physics()), Catch::Contains("not the model this renderer was made for"));

  const fs::path dir = fresh_dir("errors");
  CHECK_THROWS_WITH(VideoWriter(dir / "odd", 161, 120, 50, VideoFormat::mp4),
                    Catch::Contains("161x120") && Catch::Contains("even width and height"));
  CHECK_THROWS_AS(VideoWriter(dir / "zero_fps", 160, 120, 0, VideoFormat::png), RenderError);
  VideoWriter video(dir / "frames", 64, 64, 50, VideoFormat::png);
  video.add(renderer.render(physics));
  Image small = dmc::render::downscale(renderer.render(physics), 2);
  CHECK_THROWS_WITH(video.add(small), Catch::Contains("frame 1 is 32x32, the video is 64x64"));
  CHECK(video.frames() == 1);
}

TEST_CASE("a video runs at one frame per agent step") {
  auto task = dmc::make_task("cartpole-swingup");
  CHECK(dmc::render::frames_per_second(task->physics(), task->info().sub_steps, dmc::kActionRepeat) == Approx(50));
  const std::pair<const char*, double> rates[] = {{"pendulum-swingup", 25}, {"cup-catch", 25},
                                                  {"walker-run", 20},       {"hopper-hop", 25},
                                                  {"finger-spin", 25},      {"cheetah-run", 50},
                                                  {"humanoid-run", 20}};
  for (const auto& [name, fps] : rates) {
    INFO(name);
    auto t = dmc::make_task(name);
    CHECK(dmc::render::frames_per_second(t->physics(), t->info().sub_steps, dmc::kActionRepeat) == Approx(fps));
  }
  CHECK_THROWS_AS(dmc::render::frames_per_second(task->physics(), 0, 2), RenderError);
}
