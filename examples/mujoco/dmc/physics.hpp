#pragma once
// A MuJoCo model and its data, owned together (RAII), with the stepping order of
// dm_control and name lookups that fail loudly.

#include <mujoco/mujoco.h>

#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>

namespace dmc {

// A model file that is missing or does not compile, or a name it does not define.
class ModelError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// Finds `file` (e.g. "cartpole.xml") in the model directory: $BMPC_MUJOCO_MODELS, then
// <executable>/../share/bmpc/mujoco (installed), then the source tree's models folder.
// Throws ModelError listing every place tried.
std::filesystem::path find_model(const std::string& file);

class Physics {
 public:
  // Compiles the MJCF file at `path`; throws ModelError with the path and MuJoCo's message.
  explicit Physics(const std::filesystem::path& path);

  const mjModel* model() const noexcept { return model_.get(); }
  mjModel* model() noexcept { return model_.get(); }
  const mjData* data() const noexcept { return data_.get(); }
  mjData* data() noexcept { return data_.get(); }
  const std::filesystem::path& path() const noexcept { return path_; }

  // mj_resetData, then mj_forward: qpos = qpos0, qvel = 0, ctrl = 0, time = 0.
  void reset();
  // Recomputes every derived quantity from qpos and qvel.
  void forward();
  // One control step as dm_control takes it: mj_step `n` times, then mj_step1, so that
  // positions and velocities read afterwards match the new state.
  void step(int n);

  // Index of the named object; throws ModelError naming the file when it is absent.
  int id(mjtObj type, const char* name) const;
  int body(const char* name) const { return id(mjOBJ_BODY, name); }
  int joint(const char* name) const { return id(mjOBJ_JOINT, name); }
  int site(const char* name) const { return id(mjOBJ_SITE, name); }
  int geom(const char* name) const { return id(mjOBJ_GEOM, name); }
  int sensor(const char* name) const { return id(mjOBJ_SENSOR, name); }
  // qpos / qvel address of a named joint.
  int qpos_of(const char* joint_name) const { return model_->jnt_qposadr[joint(joint_name)]; }
  int qvel_of(const char* joint_name) const { return model_->jnt_dofadr[joint(joint_name)]; }
  // First sensordata entry of a named sensor.
  const mjtNum* sensor_data(int sensor_id) const { return data_->sensordata + model_->sensor_adr[sensor_id]; }

  // Row-major 3x3 world rotation of a body: R(a, b) = xmat[3a + b].
  double body_rotation(int body_id, int row, int col) const { return data_->xmat[9 * body_id + 3 * row + col]; }
  double total_mass() const;

 private:
  struct ModelDeleter {
    void operator()(mjModel* m) const noexcept { mj_deleteModel(m); }
  };
  struct DataDeleter {
    void operator()(mjData* d) const noexcept { mj_deleteData(d); }
  };
  std::filesystem::path path_;
  std::unique_ptr<mjModel, ModelDeleter> model_;
  std::unique_ptr<mjData, DataDeleter> data_;
};

}  // namespace dmc
