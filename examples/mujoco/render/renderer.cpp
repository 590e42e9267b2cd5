// Offscreen rendering through EGL: Mesa's surfaceless platform renders with llvmpipe in
// software, without X or a GPU (docs/video.md); a GPU's EGL device serves too.

#include <EGL/egl.h>
#include <EGL/eglext.h>

#include <algorithm>
#include <cstdio>
#include <cstring>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "render/render.hpp"

namespace dmc::render {

namespace {

constexpr int kMinSize = 16, kMaxSize = 4096;

std::string egl_error_text(const char* call) {
  char code[16];
  std::snprintf(code, sizeof code, "0x%04x", static_cast<unsigned>(eglGetError()));
  return std::string(call) + " failed (EGL error " + code + ")";
}

bool has_extension(const char* list, const char* name) {
  if (list == nullptr) return false;
  const std::size_t n = std::strlen(name);
  for (const char* p = std::strstr(list, name); p != nullptr; p = std::strstr(p + n, name)) {
    if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0')) return true;
  }
  return false;
}

// The process's one EGL display and OpenGL context, made at the first Renderer.
struct Egl {
  EGLDisplay display = EGL_NO_DISPLAY;
  EGLContext context = EGL_NO_CONTEXT;
  std::string error;  // why there is none
};

// Tries `display`: initialise, choose an RGBA8 / depth 24 / stencil 8 pbuffer config,
// make a desktop OpenGL context. Appends the reason to `why` when it fails.
bool try_display(Egl& egl, EGLDisplay display, const char* platform, std::string& why) {
  if (display == EGL_NO_DISPLAY) {
    why += std::string("\n  ") + platform + ": no display";
    return false;
  }
  EGLint major = 0, minor = 0;
  if (eglInitialize(display, &major, &minor) != EGL_TRUE) {
    why += std::string("\n  ") + platform + ": " + egl_error_text("eglInitialize");
    return false;
  }
  const EGLint attributes[] = {EGL_RED_SIZE,     8,  EGL_GREEN_SIZE,   8,
                               EGL_BLUE_SIZE,    8,  EGL_ALPHA_SIZE,   8,
                               EGL_DEPTH_SIZE,   24, EGL_STENCIL_SIZE, 8,
                               EGL_SURFACE_TYPE, EGL_PBUFFER_BIT,   EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT,
                               EGL_NONE};
  EGLConfig config = nullptr;
  EGLint count = 0;
  if (eglChooseConfig(display, attributes, &config, 1, &count) != EGL_TRUE || count < 1) {
    why += std::string("\n  ") + platform + ": no RGBA8 / depth 24 / stencil 8 OpenGL config";
    eglTerminate(display);
    return false;
  }
  if (eglBindAPI(EGL_OPENGL_API) != EGL_TRUE) {
    why += std::string("\n  ") + platform + ": " + egl_error_text("eglBindAPI(EGL_OPENGL_API)");
    eglTerminate(display);
    return false;
  }
  const EGLContext context = eglCreateContext(display, config, EGL_NO_CONTEXT, nullptr);
  if (context == EGL_NO_CONTEXT) {
    why += std::string("\n  ") + platform + ": " + egl_error_text("eglCreateContext");
    eglTerminate(display);
    return false;
  }
  egl.display = display;
  egl.context = context;
  return true;
}

Egl make_egl() {
  Egl egl;
  std::string why;
  const char* client = eglQueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
  const auto get_platform_display =
      reinterpret_cast<PFNEGLGETPLATFORMDISPLAYEXTPROC>(eglGetProcAddress("eglGetPlatformDisplayEXT"));
  // Mesa's surfaceless platform first: no window system, llvmpipe without a GPU.
  if (get_platform_display != nullptr && has_extension(client, "EGL_MESA_platform_surfaceless") &&
      try_display(egl, get_platform_display(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, nullptr),
                  "surfaceless", why)) {
    return egl;
  }
  // A GPU driver's device (e.g. NVIDIA's EGL, which has no surfaceless platform).
  const auto query_devices = reinterpret_cast<PFNEGLQUERYDEVICESEXTPROC>(eglGetProcAddress("eglQueryDevicesEXT"));
  if (get_platform_display != nullptr && query_devices != nullptr && has_extension(client, "EGL_EXT_platform_device")) {
    EGLDeviceEXT devices[8];
    EGLint n = 0;
    if (query_devices(8, devices, &n) == EGL_TRUE) {
      for (EGLint i = 0; i < n; ++i) {
        if (try_display(egl, get_platform_display(EGL_PLATFORM_DEVICE_EXT, devices[i], nullptr), "device", why)) {
          return egl;
        }
      }
    } else {
      why += "\n  device: " + egl_error_text("eglQueryDevicesEXT");
    }
  }
  egl.error =
      "no EGL device: install libegl-mesa0 and libgl1-mesa-dri (Mesa's software renderer); tried:" +
      (why.empty() ? std::string("\n  no EGL platform extension (EGL_MESA_platform_surfaceless, EGL_EXT_platform_device)")
                   : why);
  return egl;
}

Egl& egl() {
  static Egl instance = make_egl();  // thread-safe, once
  return instance;
}

// Every use of the context holds this lock.
std::mutex& egl_mutex() {
  static std::mutex m;
  return m;
}

// Makes the process's context current on this thread for a scope, under the lock, and
// restores what was current before (usually nothing), so that the next call may come
// from another thread.
class CurrentContext {
 public:
  CurrentContext() : lock_(egl_mutex()) {
    Egl& e = egl();
    if (e.context == EGL_NO_CONTEXT) throw RenderError(e.error);
    previous_display_ = eglGetCurrentDisplay();
    previous_context_ = eglGetCurrentContext();
    previous_draw_ = eglGetCurrentSurface(EGL_DRAW);
    previous_read_ = eglGetCurrentSurface(EGL_READ);
    if (previous_context_ == e.context) return;
    if (eglMakeCurrent(e.display, EGL_NO_SURFACE, EGL_NO_SURFACE, e.context) != EGL_TRUE) {
      throw RenderError("cannot use the EGL context: " + egl_error_text("eglMakeCurrent"));
    }
    switched_ = true;
  }
  ~CurrentContext() {
    if (!switched_) return;
    if (previous_context_ != EGL_NO_CONTEXT) {
      eglMakeCurrent(previous_display_, previous_draw_, previous_read_, previous_context_);
    } else {
      eglMakeCurrent(egl().display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    }
  }
  CurrentContext(const CurrentContext&) = delete;
  CurrentContext& operator=(const CurrentContext&) = delete;

 private:
  std::lock_guard<std::mutex> lock_;
  EGLDisplay previous_display_ = EGL_NO_DISPLAY;
  EGLContext previous_context_ = EGL_NO_CONTEXT;
  EGLSurface previous_draw_ = EGL_NO_SURFACE, previous_read_ = EGL_NO_SURFACE;
  bool switched_ = false;
};

std::string camera_list(const mjModel* m) {
  std::string out;
  for (int i = 0; i < m->ncam; ++i) {
    const char* name = mj_id2name(m, mjOBJ_CAMERA, i);
    out += (i > 0 ? ", " : "") + (name != nullptr ? std::string(name) : "#" + std::to_string(i));
  }
  return out;
}

struct ModelDeleter {
  void operator()(mjModel* m) const noexcept { mj_deleteModel(m); }
};

}  // namespace

Renderer::Renderer(const Physics& physics, const RenderOptions& options)
    : width_(options.width), height_(options.height) {
  const mjModel* m = physics.model();
  const std::string model = physics.path().string();
  if (width_ < kMinSize || width_ > kMaxSize || height_ < kMinSize || height_ > kMaxSize) {
    throw RenderError("render size " + std::to_string(width_) + "x" + std::to_string(height_) + " for " + model +
                      ": width and height must be in [" + std::to_string(kMinSize) + ", " +
                      std::to_string(kMaxSize) + "]");
  }
  if (options.camera.empty()) {
    camera_id_ = m->ncam > 0 ? 0 : -1;
  } else if (options.camera == "free") {
    camera_id_ = -1;
  } else {
    camera_id_ = mj_name2id(m, mjOBJ_CAMERA, options.camera.c_str());
    if (camera_id_ < 0) {
      throw RenderError("unknown camera '" + options.camera + "' for " + model + "; " +
                        (m->ncam > 0 ? "its cameras: " + camera_list(m) : std::string("it has no cameras")) +
                        " (or \"free\" for the free camera)");
    }
  }
  ngeom_ = m->ngeom;
  nmesh_ = m->nmesh;
  ntex_ = m->ntex;
  ncam_ = m->ncam;

  CurrentContext current;
  // The offscreen buffer's size is read from the model when the context is made: a copy
  // carries this renderer's size, and the Physics' own model stays untouched.
  std::unique_ptr<mjModel, ModelDeleter> sized(mj_copyModel(nullptr, m));
  if (!sized) throw RenderError("cannot copy the model of " + model + " for rendering");
  sized->vis.global.offwidth = width_;
  sized->vis.global.offheight = height_;
  // MuJoCo's default 4096² shadow map is for large windows: four texels per pixel
  // (1920² at 480², at most 2048²) looks the same and renders faster in software, and
  // small frames (thumbnails, tests) pay for no more shadow than they show.
  sized->vis.quality.shadowsize =
      std::clamp(4 * std::max(width_, height_), 256, std::max(256, std::min(sized->vis.quality.shadowsize, 2048)));
  mjv_defaultScene(&scene_);
  mjv_makeScene(m, &scene_, 2000);
  mjr_defaultContext(&context_);
  mjr_makeContext(sized.get(), &context_, mjFONTSCALE_100);
  mjr_setBuffer(mjFB_OFFSCREEN, &context_);
  if (context_.currentBuffer != mjFB_OFFSCREEN || context_.offWidth != width_ || context_.offHeight != height_) {
    mjr_freeContext(&context_);
    mjv_freeScene(&scene_);
    throw RenderError("MuJoCo could not make a " + std::to_string(width_) + "x" + std::to_string(height_) +
                      " offscreen buffer for " + model);
  }
  mjv_defaultOption(&option_);
  mjv_defaultPerturb(&perturb_);
  mjv_defaultCamera(&camera_);
  if (camera_id_ >= 0) {
    camera_.type = mjCAMERA_FIXED;
    camera_.fixedcamid = camera_id_;
  } else {
    mjv_defaultFreeCamera(m, &camera_);
  }
  frame_.width = width_;
  frame_.height = height_;
  frame_.rgb.resize(3 * static_cast<std::size_t>(width_) * height_);
  rows_.resize(frame_.rgb.size());
}

Renderer::~Renderer() {
  try {
    CurrentContext current;
    mjr_freeContext(&context_);
  } catch (...) {
    // Without the context its GL objects go with the process; the CPU side is freed below.
    mjr_freeContext(&context_);
  }
  mjv_freeScene(&scene_);
}

const Image& Renderer::render(const Physics& physics) { return draw(physics, false); }

const Image& Renderer::render_segmentation(const Physics& physics) { return draw(physics, true); }

const Image& Renderer::draw(const Physics& physics, bool segmentation) {
  const mjModel* m = physics.model();
  if (m->ngeom != ngeom_ || m->nmesh != nmesh_ || m->ntex != ntex_ || m->ncam != ncam_) {
    throw RenderError("Renderer::render: " + physics.path().string() +
                      " is not the model this renderer was made for");
  }
  CurrentContext current;
  // mjv_updateScene takes mjData as mutable for its scratch stack, which it restores.
  mjv_updateScene(m, const_cast<mjData*>(physics.data()), &option_, &perturb_, &camera_, mjCAT_ALL, &scene_);
  // IDCOLOR: each geom drawn in the colour of its scene index + 1.
  scene_.flags[mjRND_SEGMENT] = segmentation ? 1 : 0;
  scene_.flags[mjRND_IDCOLOR] = segmentation ? 1 : 0;
  segmented_ = false;
  const mjrRect viewport{0, 0, width_, height_};
  mjr_setBuffer(mjFB_OFFSCREEN, &context_);  // another renderer may have bound its own
  mjr_render(viewport, &scene_, &context_);
  mjr_readPixels(rows_.data(), nullptr, viewport, &context_);
  // OpenGL's rows come bottom-up.
  const std::size_t row = 3 * static_cast<std::size_t>(width_);
  for (int y = 0; y < height_; ++y) {
    std::memcpy(frame_.pixel(0, y), rows_.data() + static_cast<std::size_t>(height_ - 1 - y) * row, row);
  }
  segmented_ = segmentation;
  return frame_;
}

int Renderer::geom_at(int x, int y) const {
  if (!segmented_) throw RenderError("Renderer::geom_at needs a render_segmentation() first");
  if (x < 0 || y < 0 || x >= width_ || y >= height_) return -1;
  const unsigned char* p = frame_.pixel(x, y);
  // IDCOLOR: the colour is the scene geom's index + 1, red the low byte.
  const int id = p[0] | (p[1] << 8) | (p[2] << 16);
  if (id == 0 || id > scene_.ngeom) return -1;
  const mjvGeom& g = scene_.geoms[id - 1];
  return g.objtype == mjOBJ_GEOM ? g.objid : -1;
}

}  // namespace dmc::render
