// Run output of the coordinator (DESIGN.md section 7, contract): DIR/run.h5 and DIR/run.xdmf.
//
// run.h5 root attributes: dx, dt, dem_substeps, rho0, nx, ny, nz, origin (SI), scene (text),
//     centreline_point [3], centreline_axis (the line agglomerate distances are measured from).
// /fields/<step as 10 digits>/{density, velocity, solid_fraction}: SI, C order [z][y][x]
//     (velocity [z][y][x][3]), attributes step, time.
// /particles/<step as 10 digits>/{id, radius, position, velocity, angular_velocity, hydro_force,
//     hydro_torque, contact_force}: SI, [N] or [N][3], attributes step, time; when the frame has
//     them, agglomerate [N] (int64, the particle's agglomerate at the frame, 0 the largest),
//     wall_contact [N] (uint8, 1: touches a wall or surface) and contact_pairs [M][2] (int64 ids).
// The file is flushed after every frame, so a run that stops early leaves a readable file with
// every completed frame; run.xdmf is rewritten after every frame for the same reason.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <stdexcept>
#include <string>
#include <vector>

namespace coord {

struct RunAttributes {
  double dx = 0, dt = 0, rho0 = 0;
  int dem_substeps = 0;
  int nx = 0, ny = 0, nz = 0;  // 0 when the scene has no fluid
  std::array<double, 3> origin{};
  std::string scene_text;
  std::array<double, 3> centreline_point{};
  int centreline_axis = 0;
};

struct FieldFrame {  // SI units
  std::int64_t step = 0;
  double time = 0;
  std::vector<double> density;         // nx*ny*nz
  std::vector<double> velocity;        // nx*ny*nz*3
  std::vector<double> solid_fraction;  // nx*ny*nz
};

struct ParticleFrame {  // SI units, [N] or [N][3] flattened row-major
  std::int64_t step = 0;
  double time = 0;
  std::vector<std::int64_t> id;
  std::vector<double> radius;
  std::vector<double> position, velocity, angular_velocity;
  std::vector<double> hydro_force, hydro_torque, contact_force;
  std::vector<std::int64_t> agglomerate;   // [N] or empty (not written)
  std::vector<std::uint8_t> wall_contact;  // [N] or empty (not written)
  std::vector<std::int64_t> contact_pairs;  // [M][2], written with the two above
};

// Throws OutputError (a std::runtime_error) naming the file when it cannot be created or written.
class OutputError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// What an existing DIR/run.h5 says of the run that wrote it (for `resume`, read only).
struct RunFileIdentity {
  bool exists = false;    // there is a DIR/run.h5
  bool readable = false;  // it opens as HDF5 and has its root attribute `scene`
  std::string scene_text;
};
RunFileIdentity read_run_identity(const std::filesystem::path& dir);

class RunWriter {
 public:
  RunWriter(const std::filesystem::path& dir, const RunAttributes& attributes);
  // Resuming a run from a checkpoint at `keep_through_step`: a new run.h5 takes the frames of the
  // existing one up to and including that step (bit for bit, by HDF5 object copy) and drops the
  // later ones, which the resumed run writes again. An existing run.h5 that cannot be read is
  // kept as run.h5.unreadable and the new file starts empty; notes() says so.
  RunWriter(const std::filesystem::path& dir, const RunAttributes& attributes, std::int64_t keep_through_step);
  const std::vector<std::string>& notes() const;
  ~RunWriter();
  RunWriter(const RunWriter&) = delete;
  RunWriter& operator=(const RunWriter&) = delete;

  void write_fields(const FieldFrame& frame);
  void write_particles(const ParticleFrame& frame);
  void close();  // idempotent; the destructor calls it

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace coord
