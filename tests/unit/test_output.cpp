// Unit tests of the run-output writer (coordinator/output.hpp): writes small runs into a temp
// directory and reads run.h5 back with the HDF5 C API, and checks run.xdmf.
#include "output.hpp"

#include <gtest/gtest.h>
#include <hdf5.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <set>
#include <sstream>
#include <string>
#include <vector>

extern char** environ;

namespace {

namespace fs = std::filesystem;
using coord::FieldFrame;
using coord::OutputError;
using coord::ParticleFrame;
using coord::RunAttributes;
using coord::RunWriter;

// ---- reading helpers (HDF5 C API) -------------------------------------------------------------

struct H {  // closes an hid_t on scope exit
  hid_t id;
  herr_t (*closer)(hid_t);
  H(hid_t i, herr_t (*c)(hid_t)) : id(i), closer(c) {}
  H(const H&) = delete;
  H& operator=(const H&) = delete;
  ~H() {
    if (id >= 0) closer(id);
  }
  operator hid_t() const { return id; }
};

std::set<std::string> attribute_names(hid_t obj) {
  std::set<std::string> names;
  hsize_t idx = 0;
  H5Aiterate2(
      obj, H5_INDEX_NAME, H5_ITER_INC, &idx,
      [](hid_t, const char* name, const H5A_info_t*, void* data) -> herr_t {
        static_cast<std::set<std::string>*>(data)->insert(name);
        return 0;
      },
      &names);
  return names;
}

std::vector<std::string> member_names(hid_t file, const char* group) {
  std::vector<std::string> names;
  H g(H5Gopen2(file, group, H5P_DEFAULT), H5Gclose);
  if (g < 0) return names;
  H5G_info_t info;
  if (H5Gget_info(g, &info) < 0) return names;
  for (hsize_t i = 0; i < info.nlinks; ++i) {
    char buf[256] = {};
    H5Lget_name_by_idx(g, ".", H5_INDEX_NAME, H5_ITER_INC, i, buf, sizeof buf, H5P_DEFAULT);
    names.emplace_back(buf);
  }
  return names;
}

// Scalar attribute; also checks its HDF5 class and that it is a scalar.
double attr_double(hid_t obj, const char* name) {
  H a(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  EXPECT_GE(a.id, 0) << name;
  H type(H5Aget_type(a), H5Tclose);
  EXPECT_EQ(H5Tget_class(type), H5T_FLOAT) << name;
  H space(H5Aget_space(a), H5Sclose);
  EXPECT_EQ(H5Sget_simple_extent_type(space), H5S_SCALAR) << name;
  double v = -12345;
  EXPECT_GE(H5Aread(a, H5T_NATIVE_DOUBLE, &v), 0) << name;
  return v;
}

std::int64_t attr_int(hid_t obj, const char* name) {
  H a(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  EXPECT_GE(a.id, 0) << name;
  H type(H5Aget_type(a), H5Tclose);
  EXPECT_EQ(H5Tget_class(type), H5T_INTEGER) << name;
  H space(H5Aget_space(a), H5Sclose);
  EXPECT_EQ(H5Sget_simple_extent_type(space), H5S_SCALAR) << name;
  std::int64_t v = -12345;
  EXPECT_GE(H5Aread(a, H5T_NATIVE_INT64, &v), 0) << name;
  return v;
}

std::string attr_string(hid_t obj, const char* name) {
  H a(H5Aopen(obj, name, H5P_DEFAULT), H5Aclose);
  EXPECT_GE(a.id, 0) << name;
  H type(H5Aget_type(a), H5Tclose);
  EXPECT_EQ(H5Tget_class(type), H5T_STRING) << name;
  EXPECT_FALSE(H5Tis_variable_str(type) > 0) << name << " expected fixed-length";
  const size_t size = H5Tget_size(type);
  std::string s(size, '\0');
  EXPECT_GE(H5Aread(a, type, s.data()), 0) << name;
  s.resize(std::min(s.size(), s.find('\0')));  // null padding
  return s;
}

template <class T>
struct Dataset {
  std::vector<hsize_t> dims;
  std::vector<T> values;
  H5T_class_t type_class = H5T_NO_CLASS;
  size_t type_size = 0;
};

template <class T>
Dataset<T> read_dataset(hid_t file, const std::string& path) {
  Dataset<T> d;
  H ds(H5Dopen2(file, path.c_str(), H5P_DEFAULT), H5Dclose);
  EXPECT_GE(ds.id, 0) << path;
  if (ds < 0) return d;
  H type(H5Dget_type(ds), H5Tclose);
  d.type_class = H5Tget_class(type);
  d.type_size = H5Tget_size(type);
  H space(H5Dget_space(ds), H5Sclose);
  const int rank = H5Sget_simple_extent_ndims(space);
  d.dims.resize(static_cast<size_t>(rank));
  H5Sget_simple_extent_dims(space, d.dims.data(), nullptr);
  hsize_t n = 1;
  for (auto x : d.dims) n *= x;
  d.values.resize(n);
  const hid_t mem = std::is_same_v<T, double> ? H5T_NATIVE_DOUBLE : H5T_NATIVE_INT64;
  if (n > 0) {
    EXPECT_GE(H5Dread(ds, mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, d.values.data()), 0) << path;
  }
  return d;
}

std::string read_text(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

size_t count_of(const std::string& hay, const std::string& needle) {
  size_t n = 0;
  for (size_t pos = hay.find(needle); pos != std::string::npos; pos = hay.find(needle, pos + 1)) ++n;
  return n;
}

// Minimal well-formedness check for the XML we write (no CDATA, no comments): every start tag
// is closed in order, attributes are quoted, a single root element named Xdmf.
::testing::AssertionResult well_formed_xml(const std::string& xml) {
  std::vector<std::string> stack;
  int roots = 0;
  size_t i = 0;
  while ((i = xml.find('<', i)) != std::string::npos) {
    const size_t end = xml.find('>', i);
    if (end == std::string::npos) return ::testing::AssertionFailure() << "unterminated tag";
    const std::string tag = xml.substr(i + 1, end - i - 1);
    i = end + 1;
    if (tag.empty()) return ::testing::AssertionFailure() << "empty tag";
    if (tag[0] == '?' || tag[0] == '!') continue;
    if (count_of(tag, "\"") % 2 != 0) return ::testing::AssertionFailure() << "unbalanced quotes in <" << tag << ">";
    if (tag[0] == '/') {
      const std::string name = tag.substr(1);
      if (stack.empty() || stack.back() != name) return ::testing::AssertionFailure() << "unexpected </" << name << ">";
      stack.pop_back();
      continue;
    }
    const std::string name = tag.substr(0, tag.find_first_of(" \t\n/"));
    if (stack.empty()) {
      ++roots;
      if (name != "Xdmf") return ::testing::AssertionFailure() << "root is <" << name << ">";
    }
    if (tag.back() != '/') stack.push_back(name);
  }
  if (!stack.empty()) return ::testing::AssertionFailure() << "<" << stack.back() << "> not closed";
  if (roots != 1) return ::testing::AssertionFailure() << roots << " root elements";
  return ::testing::AssertionSuccess();
}

// ---- test data --------------------------------------------------------------------------------

RunAttributes grid_attributes() {
  RunAttributes a;
  a.dx = 2.5e-6;
  a.dt = 1.25e-7;
  a.rho0 = 998.2;
  a.dem_substeps = 100;
  a.nx = 4;  // all different, so a swapped axis shows
  a.ny = 3;
  a.nz = 2;
  a.origin = {1.5e-6, -2.0e-6, 3.25e-6};
  a.centreline_point = {6.5e-6, 1.75e-6, 5.75e-6};
  a.centreline_axis = 2;
  a.scene_text = "# test scene\nname: \"duct\"\nfluid { nx: 4 ny: 3 nz: 2 }\n";
  return a;
}

FieldFrame make_fields(const RunAttributes& a, std::int64_t step, double time) {
  FieldFrame f;
  f.step = step;
  f.time = time;
  for (int z = 0; z < a.nz; ++z)
    for (int y = 0; y < a.ny; ++y)
      for (int x = 0; x < a.nx; ++x) {
        f.density.push_back(1000.0 + x + 10.0 * y + 100.0 * z + static_cast<double>(step));
        f.solid_fraction.push_back(0.01 * (x + a.nx * (y + a.ny * z)));
        for (int c = 0; c < 3; ++c) f.velocity.push_back(c + 10.0 * x + 100.0 * y + 1000.0 * z + 1e-3 * step);
      }
  return f;
}

ParticleFrame make_particles(std::int64_t step, double time, int n) {
  ParticleFrame p;
  p.step = step;
  p.time = time;
  for (int i = 0; i < n; ++i) {
    p.id.push_back(1000000000000LL + 7 * i);  // needs 64 bits
    p.radius.push_back(1e-6 * (i + 1));
    for (int c = 0; c < 3; ++c) {
      const double base = i * 10.0 + c + 1e-3 * step;
      p.position.push_back(base);
      p.velocity.push_back(base + 0.1);
      p.angular_velocity.push_back(base + 0.2);
      p.hydro_force.push_back(base + 0.3);
      p.hydro_torque.push_back(base + 0.4);
      p.contact_force.push_back(base + 0.5);
    }
  }
  return p;
}

void expect_fields_group(hid_t file, const RunAttributes& a, const FieldFrame& f) {
  char name[32];
  std::snprintf(name, sizeof name, "/fields/%010lld", static_cast<long long>(f.step));
  SCOPED_TRACE(name);
  H g(H5Gopen2(file, name, H5P_DEFAULT), H5Gclose);
  ASSERT_GE(g.id, 0);
  EXPECT_EQ(attribute_names(g), (std::set<std::string>{"step", "time"}));
  EXPECT_EQ(attr_int(g, "step"), f.step);
  EXPECT_EQ(attr_double(g, "time"), f.time);
  EXPECT_EQ(member_names(file, name), (std::vector<std::string>{"density", "solid_fraction", "velocity"}));
  const auto nz = static_cast<hsize_t>(a.nz), ny = static_cast<hsize_t>(a.ny), nx = static_cast<hsize_t>(a.nx);
  const std::string base = name;
  auto density = read_dataset<double>(file, base + "/density");
  EXPECT_EQ(density.dims, (std::vector<hsize_t>{nz, ny, nx}));
  EXPECT_EQ(density.type_class, H5T_FLOAT);
  EXPECT_EQ(density.type_size, 8u);
  EXPECT_EQ(density.values, f.density);
  auto velocity = read_dataset<double>(file, base + "/velocity");
  EXPECT_EQ(velocity.dims, (std::vector<hsize_t>{nz, ny, nx, 3}));
  EXPECT_EQ(velocity.type_size, 8u);
  EXPECT_EQ(velocity.values, f.velocity);
  auto solid = read_dataset<double>(file, base + "/solid_fraction");
  EXPECT_EQ(solid.dims, (std::vector<hsize_t>{nz, ny, nx}));
  EXPECT_EQ(solid.values, f.solid_fraction);
  // C order [z][y][x]: element (z=1, y=2, x=3) of density.
  if (density.values.size() == nz * ny * nx) {
    EXPECT_EQ(density.values[(1 * ny + 2) * nx + 3], 1000.0 + 3 + 20 + 100 + f.step);
  }
}

void expect_particles_group(hid_t file, const ParticleFrame& p) {
  char name[32];
  std::snprintf(name, sizeof name, "/particles/%010lld", static_cast<long long>(p.step));
  SCOPED_TRACE(name);
  H g(H5Gopen2(file, name, H5P_DEFAULT), H5Gclose);
  ASSERT_GE(g.id, 0);
  EXPECT_EQ(attribute_names(g), (std::set<std::string>{"step", "time"}));
  EXPECT_EQ(attr_int(g, "step"), p.step);
  EXPECT_EQ(attr_double(g, "time"), p.time);
  EXPECT_EQ(member_names(file, name),
            (std::vector<std::string>{"angular_velocity", "contact_force", "hydro_force", "hydro_torque", "id",
                                      "position", "radius", "velocity"}));
  const auto n = static_cast<hsize_t>(p.id.size());
  const std::string base = name;
  auto id = read_dataset<std::int64_t>(file, base + "/id");
  EXPECT_EQ(id.dims, (std::vector<hsize_t>{n}));
  EXPECT_EQ(id.type_class, H5T_INTEGER);
  EXPECT_EQ(id.type_size, 8u);
  EXPECT_EQ(id.values, p.id);
  auto radius = read_dataset<double>(file, base + "/radius");
  EXPECT_EQ(radius.dims, (std::vector<hsize_t>{n}));
  EXPECT_EQ(radius.type_class, H5T_FLOAT);
  EXPECT_EQ(radius.values, p.radius);
  const std::pair<const char*, const std::vector<double>*> vectors[] = {
      {"position", &p.position},       {"velocity", &p.velocity},         {"angular_velocity", &p.angular_velocity},
      {"hydro_force", &p.hydro_force}, {"hydro_torque", &p.hydro_torque}, {"contact_force", &p.contact_force}};
  for (const auto& [vname, values] : vectors) {
    auto d = read_dataset<double>(file, base + "/" + vname);
    EXPECT_EQ(d.dims, (std::vector<hsize_t>{n, 3})) << vname;
    EXPECT_EQ(d.type_class, H5T_FLOAT) << vname;
    EXPECT_EQ(d.type_size, 8u) << vname;
    EXPECT_EQ(d.values, *values) << vname;
  }
}

void expect_root_attributes(hid_t file, const RunAttributes& a) {
  H root(H5Gopen2(file, "/", H5P_DEFAULT), H5Gclose);
  ASSERT_GE(root.id, 0);
  EXPECT_EQ(attribute_names(root),
            (std::set<std::string>{"centreline_axis", "centreline_point", "dem_substeps", "dt", "dx", "nx", "ny", "nz",
                                   "origin", "rho0", "scene"}));
  EXPECT_EQ(attr_double(root, "dx"), a.dx);
  EXPECT_EQ(attr_double(root, "dt"), a.dt);
  EXPECT_EQ(attr_double(root, "rho0"), a.rho0);
  EXPECT_EQ(attr_int(root, "dem_substeps"), a.dem_substeps);
  EXPECT_EQ(attr_int(root, "nx"), a.nx);
  EXPECT_EQ(attr_int(root, "ny"), a.ny);
  EXPECT_EQ(attr_int(root, "nz"), a.nz);
  EXPECT_EQ(attr_string(root, "scene"), a.scene_text);
  EXPECT_EQ(attr_int(root, "centreline_axis"), a.centreline_axis);
  for (const auto& [name, expected] : {std::pair{"origin", a.origin}, std::pair{"centreline_point", a.centreline_point}}) {
    H at(H5Aopen(root, name, H5P_DEFAULT), H5Aclose);
    ASSERT_GE(at.id, 0);
    H space(H5Aget_space(at), H5Sclose);
    ASSERT_EQ(H5Sget_simple_extent_ndims(space), 1);
    hsize_t dims[1] = {0};
    H5Sget_simple_extent_dims(space, dims, nullptr);
    EXPECT_EQ(dims[0], 3u);
    std::array<double, 3> value{};
    ASSERT_GE(H5Aread(at, H5T_NATIVE_DOUBLE, value.data()), 0);
    EXPECT_EQ(value, expected) << name;
  }
}

// ---- reader in a separate process -------------------------------------------------------------
// When COORD_OUTPUT_TEST_READER=PATH is set, this binary is the reader child: before main runs,
// it opens PATH read-only (a fresh HDF5 library state), checks it has
// COORD_OUTPUT_TEST_EXPECT="FIELD_FRAMES PARTICLE_FRAMES" frames and a readable density value,
// and exits with 0 on success.

int reader_child(const char* path) {
  int want_fields = -1, want_particles = -1;
  if (const char* e = std::getenv("COORD_OUTPUT_TEST_EXPECT")) std::sscanf(e, "%d %d", &want_fields, &want_particles);
  const hid_t file = H5Fopen(path, H5F_ACC_RDONLY, H5P_DEFAULT);
  if (file < 0) {
    std::fprintf(stderr, "reader child: H5Fopen(%s) failed\n", path);
    return 10;
  }
  int rc = 0;
  const auto fields = member_names(file, "/fields");
  const auto particles = member_names(file, "/particles");
  if (static_cast<int>(fields.size()) != want_fields || static_cast<int>(particles.size()) != want_particles) {
    std::fprintf(stderr, "reader child: %zu field and %zu particle frames, expected %d and %d\n", fields.size(),
                 particles.size(), want_fields, want_particles);
    rc = 11;
  } else if (!fields.empty()) {
    const std::string ds_path = "/fields/" + fields.front() + "/density";
    const hid_t ds = H5Dopen2(file, ds_path.c_str(), H5P_DEFAULT);
    std::vector<double> v;
    if (ds >= 0) {
      const hid_t space = H5Dget_space(ds);
      v.resize(static_cast<size_t>(std::max<hssize_t>(0, H5Sget_simple_extent_npoints(space))));
      H5Sclose(space);
    }
    if (ds < 0 || v.empty() || H5Dread(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, v.data()) < 0 ||
        v[0] != 1000.0) {
      std::fprintf(stderr, "reader child: cannot read %s\n", ds_path.c_str());
      rc = 12;
    }
    if (ds >= 0) H5Dclose(ds);
  }
  if (H5Fclose(file) < 0) rc = 13;
  return rc;
}

[[maybe_unused]] const bool reader_child_hook = [] {
  if (const char* path = std::getenv("COORD_OUTPUT_TEST_READER")) std::_Exit(reader_child(path));
  return false;
}();

// Runs this binary as a reader of `file`; returns its exit status (or -1).
int run_reader_process(const fs::path& file, int fields, int particles) {
  std::vector<std::string> env_store;
  for (char** e = environ; *e; ++e) {
    const std::string_view kv(*e);
    if (kv.starts_with("COORD_OUTPUT_TEST_") || kv.starts_with("HDF5_USE_FILE_LOCKING=")) continue;
    env_store.emplace_back(kv);
  }
  // The writer holds HDF5's file lock while it is open; a reader in another process opts out.
  // Without it the child's H5Fopen fails with "unable to lock file, errno = 11".
  env_store.emplace_back("HDF5_USE_FILE_LOCKING=FALSE");
  env_store.push_back("COORD_OUTPUT_TEST_READER=" + file.string());
  env_store.push_back("COORD_OUTPUT_TEST_EXPECT=" + std::to_string(fields) + " " + std::to_string(particles));
  std::vector<char*> envp;
  for (auto& s : env_store) envp.push_back(s.data());
  envp.push_back(nullptr);
  char arg0[] = "output_test_reader";
  char* argv[] = {arg0, nullptr};
  pid_t pid = 0;
  if (posix_spawn(&pid, "/proc/self/exe", nullptr, nullptr, argv, envp.data()) != 0) return -1;
  int status = 0;
  if (waitpid(pid, &status, 0) != pid) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// ---- fixture ----------------------------------------------------------------------------------

class RunWriterTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / ("coord_output_test_" + std::to_string(getpid()) + "_" + info->name());
    fs::remove_all(dir_);
  }
  void TearDown() override {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  fs::path dir_;
};

TEST_F(RunWriterTest, WritesFieldsAndParticlesAndReadsThemBack) {
  const RunAttributes a = grid_attributes();
  const FieldFrame f0 = make_fields(a, 0, 0.0);
  const FieldFrame f1 = make_fields(a, 100, 1.25e-5);
  const ParticleFrame p0 = make_particles(0, 0.0, 3);
  const ParticleFrame p1 = make_particles(100, 1.25e-5, 5);
  const fs::path out = dir_ / "nested" / "out";  // created with its parents
  {
    RunWriter w(out, a);
    EXPECT_TRUE(fs::exists(out / "run.xdmf"));
    w.write_fields(f0);
    w.write_particles(p0);
    {  // run.xdmf is rewritten after every frame and only holds the frames written so far
      const std::string x = read_text(out / "run.xdmf");
      EXPECT_TRUE(well_formed_xml(x));
      EXPECT_NE(x.find("run.h5:/fields/0000000000/density"), std::string::npos);
      EXPECT_NE(x.find("run.h5:/particles/0000000000/position"), std::string::npos);
      EXPECT_EQ(x.find("0000000100"), std::string::npos);
    }
    w.write_fields(f1);
    w.write_particles(p1);
    EXPECT_FALSE(fs::exists(out / "run.xdmf.tmp"));
    w.close();
    w.close();  // idempotent
  }

  const hid_t file = H5Fopen((out / "run.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  expect_root_attributes(file, a);
  EXPECT_EQ(member_names(file, "/"), (std::vector<std::string>{"fields", "particles"}));
  EXPECT_EQ(member_names(file, "/fields"), (std::vector<std::string>{"0000000000", "0000000100"}));
  EXPECT_EQ(member_names(file, "/particles"), (std::vector<std::string>{"0000000000", "0000000100"}));
  expect_fields_group(file, a, f0);
  expect_fields_group(file, a, f1);
  expect_particles_group(file, p0);
  expect_particles_group(file, p1);
  EXPECT_GE(H5Fclose(file), 0);

  // run.xdmf: both temporal collections, the mesh, the times and every data reference with
  // the dimensions of the dataset it names.
  const std::string x = read_text(out / "run.xdmf");
  EXPECT_TRUE(well_formed_xml(x));
  EXPECT_EQ(x.rfind("<?xml", 0), 0u);
  EXPECT_EQ(count_of(x, "CollectionType=\"Temporal\""), 2u);
  EXPECT_EQ(count_of(x, "<Grid Name=\"fields_"), 2u);
  EXPECT_EQ(count_of(x, "<Grid Name=\"particles_"), 2u);
  EXPECT_EQ(count_of(x, "TopologyType=\"3DCoRectMesh\" Dimensions=\"3 4 5\""), 2u);
  EXPECT_EQ(count_of(x, "GeometryType=\"ORIGIN_DXDYDZ\""), 2u);
  EXPECT_EQ(count_of(x, "Format=\"XML\">3.25e-06 -2e-06 1.5e-06</DataItem>"), 2u);  // z y x
  EXPECT_EQ(count_of(x, "Format=\"XML\">2.5e-06 2.5e-06 2.5e-06</DataItem>"), 2u);
  EXPECT_EQ(count_of(x, "<Time Value=\"0\"/>"), 2u);
  EXPECT_EQ(count_of(x, "<Time Value=\"1.25e-05\"/>"), 2u);
  for (const char* step : {"0000000000", "0000000100"}) {
    const std::string fp = std::string("run.h5:/fields/") + step + "/";
    EXPECT_NE(x.find("Dimensions=\"2 3 4\" NumberType=\"Float\" Precision=\"8\" "
                     "Format=\"HDF\">" +
                     fp + "density<"),
              std::string::npos);
    EXPECT_NE(x.find("Dimensions=\"2 3 4 3\" NumberType=\"Float\" Precision=\"8\" "
                     "Format=\"HDF\">" +
                     fp + "velocity<"),
              std::string::npos);
    EXPECT_NE(x.find("Dimensions=\"2 3 4\" NumberType=\"Float\" Precision=\"8\" "
                     "Format=\"HDF\">" +
                     fp + "solid_fraction<"),
              std::string::npos);
  }
  EXPECT_EQ(count_of(x, "Center=\"Cell\""), 6u);
  EXPECT_EQ(count_of(x, "AttributeType=\"Vector\" Center=\"Cell\""), 2u);
  for (const auto& [step, n] : {std::pair{"0000000000", 3}, std::pair{"0000000100", 5}}) {
    const std::string pp = std::string("run.h5:/particles/") + step + "/";
    const std::string N = std::to_string(n);
    EXPECT_NE(x.find("TopologyType=\"Polyvertex\" NumberOfElements=\"" + N + "\""), std::string::npos);
    EXPECT_NE(x.find("Dimensions=\"" + N +
                     " 3\" NumberType=\"Float\" Precision=\"8\" "
                     "Format=\"HDF\">" +
                     pp + "position<"),
              std::string::npos);
    for (const char* v : {"velocity", "hydro_force", "contact_force"})
      EXPECT_NE(x.find("Dimensions=\"" + N +
                       " 3\" NumberType=\"Float\" Precision=\"8\" "
                       "Format=\"HDF\">" +
                       pp + v + "<"),
                std::string::npos)
          << v;
    EXPECT_NE(x.find("Dimensions=\"" + N +
                     "\" NumberType=\"Float\" Precision=\"8\" "
                     "Format=\"HDF\">" +
                     pp + "radius<"),
              std::string::npos);
    EXPECT_NE(x.find("Dimensions=\"" + N +
                     "\" NumberType=\"Int\" Precision=\"8\" "
                     "Format=\"HDF\">" +
                     pp + "id<"),
              std::string::npos);
  }
  EXPECT_EQ(count_of(x, "GeometryType=\"XYZ\""), 2u);
}

TEST_F(RunWriterTest, ParticleOnlyRun) {
  RunAttributes a;
  a.dt = 1e-6;
  a.dem_substeps = 50;
  a.origin = {0, 0, 0};
  a.scene_text = "particles only";
  const ParticleFrame p0 = make_particles(0, 0.0, 2);
  const ParticleFrame p1 = make_particles(7, 7e-6, 2);
  {
    RunWriter w(dir_, a);
    w.write_particles(p0);
    w.write_particles(p1);
    FieldFrame f;  // a run without a fluid grid has no field frames
    EXPECT_THROW(w.write_fields(f), std::invalid_argument);
  }  // the destructor closes
  const hid_t file = H5Fopen((dir_ / "run.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  expect_root_attributes(file, a);
  EXPECT_TRUE(member_names(file, "/fields").empty());
  EXPECT_EQ(member_names(file, "/particles"), (std::vector<std::string>{"0000000000", "0000000007"}));
  expect_particles_group(file, p0);
  expect_particles_group(file, p1);
  EXPECT_GE(H5Fclose(file), 0);

  const std::string x = read_text(dir_ / "run.xdmf");
  EXPECT_TRUE(well_formed_xml(x));
  EXPECT_EQ(x.find("3DCoRectMesh"), std::string::npos);
  EXPECT_EQ(x.find("/fields/"), std::string::npos);
  EXPECT_EQ(count_of(x, "CollectionType=\"Temporal\""), 1u);
  EXPECT_EQ(count_of(x, "TopologyType=\"Polyvertex\" NumberOfElements=\"2\""), 2u);
  EXPECT_EQ(count_of(x, "<Time Value=\"7e-06\"/>"), 1u);
}

TEST_F(RunWriterTest, EmptyParticleFrameIsWrittenButLeftOutOfXdmf) {
  RunAttributes a;
  {
    RunWriter w(dir_, a);
    w.write_particles(make_particles(0, 0.0, 0));
    w.write_particles(make_particles(1, 1.0, 1));
  }
  const hid_t file = H5Fopen((dir_ / "run.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  expect_particles_group(file, make_particles(0, 0.0, 0));
  expect_particles_group(file, make_particles(1, 1.0, 1));
  EXPECT_GE(H5Fclose(file), 0);
  const std::string x = read_text(dir_ / "run.xdmf");
  EXPECT_TRUE(well_formed_xml(x));
  EXPECT_EQ(x.find("/particles/0000000000/"), std::string::npos);
  EXPECT_NE(x.find("/particles/0000000001/position"), std::string::npos);
}

TEST_F(RunWriterTest, RejectsInconsistentFrames) {
  const RunAttributes a = grid_attributes();
  RunWriter w(dir_, a);
  {
    FieldFrame f = make_fields(a, 1, 0.0);
    f.density.pop_back();
    EXPECT_THROW(w.write_fields(f), std::invalid_argument);
  }
  {
    FieldFrame f = make_fields(a, 1, 0.0);
    f.velocity.resize(f.density.size());  // [z][y][x] instead of [z][y][x][3]
    EXPECT_THROW(w.write_fields(f), std::invalid_argument);
  }
  {
    FieldFrame f = make_fields(a, 1, 0.0);
    f.solid_fraction.push_back(0);
    EXPECT_THROW(w.write_fields(f), std::invalid_argument);
  }
  {
    FieldFrame f = make_fields(a, -1, 0.0);
    EXPECT_THROW(w.write_fields(f), std::invalid_argument);
  }
  for (int which = 0; which < 7; ++which) {
    ParticleFrame p = make_particles(1, 0.0, 3);
    std::vector<double>* arrays[] = {&p.radius,      &p.position,     &p.velocity,     &p.angular_velocity,
                                     &p.hydro_force, &p.hydro_torque, &p.contact_force};
    arrays[which]->pop_back();
    EXPECT_THROW(w.write_particles(p), std::invalid_argument) << which;
  }
  {
    ParticleFrame p = make_particles(1, 0.0, 3);
    p.id.push_back(99);
    EXPECT_THROW(w.write_particles(p), std::invalid_argument);
  }
  // Nothing of the rejected frames reached the file; a good frame still goes in, once.
  w.write_fields(make_fields(a, 1, 0.5));
  EXPECT_THROW(w.write_fields(make_fields(a, 1, 0.5)), std::invalid_argument);
  w.write_particles(make_particles(1, 0.5, 3));
  EXPECT_THROW(w.write_particles(make_particles(1, 0.5, 3)), std::invalid_argument);
  w.close();
  EXPECT_THROW(w.write_fields(make_fields(a, 2, 1.0)), std::logic_error);

  const hid_t file = H5Fopen((dir_ / "run.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  EXPECT_EQ(member_names(file, "/fields"), (std::vector<std::string>{"0000000001"}));
  EXPECT_EQ(member_names(file, "/particles"), (std::vector<std::string>{"0000000001"}));
  EXPECT_GE(H5Fclose(file), 0);
}

TEST_F(RunWriterTest, RejectsMixedZeroGrid) {
  RunAttributes a = grid_attributes();
  a.ny = 0;
  EXPECT_THROW(RunWriter(dir_, a), std::invalid_argument);
}

TEST_F(RunWriterTest, UncreatableDirectoryThrowsOutputErrorNamingIt) {
  fs::create_directories(dir_);
  const fs::path blocker = dir_ / "a_file";
  std::ofstream(blocker) << "not a directory";
  const fs::path bad = blocker / "sub" / "dir";
  try {
    RunWriter w(bad, grid_attributes());
    FAIL() << "no exception";
  } catch (const OutputError& e) {
    EXPECT_NE(std::string(e.what()).find(bad.string()), std::string::npos) << e.what();
  }
  // DIR itself an existing regular file
  try {
    RunWriter w(blocker, grid_attributes());
    FAIL() << "no exception";
  } catch (const OutputError& e) {
    EXPECT_NE(std::string(e.what()).find(blocker.string()), std::string::npos) << e.what();
  }
}

TEST_F(RunWriterTest, HdfFailureThrowsOutputErrorNamingFile) {
  fs::create_directories(dir_ / "run.h5");  // a directory where the file should go
  try {
    RunWriter w(dir_, grid_attributes());
    FAIL() << "no exception";
  } catch (const OutputError& e) {
    EXPECT_NE(std::string(e.what()).find((dir_ / "run.h5").string()), std::string::npos) << e.what();
  }
}

TEST_F(RunWriterTest, LargeSceneTextRoundTrips) {
  RunAttributes a = grid_attributes();
  a.scene_text.clear();
  while (a.scene_text.size() < 200000) a.scene_text += "particle { radius: 1e-6 } # padding\n";
  { RunWriter w(dir_, a); }
  const hid_t file = H5Fopen((dir_ / "run.h5").c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  expect_root_attributes(file, a);
  EXPECT_GE(H5Fclose(file), 0);
}

TEST_F(RunWriterTest, FlushedFileIsReadableByAnotherProcessBeforeClose) {
  const RunAttributes a = grid_attributes();
  RunWriter w(dir_, a);
  const fs::path h5 = dir_ / "run.h5";
  EXPECT_EQ(run_reader_process(h5, 0, 0), 0);
  w.write_fields(make_fields(a, 0, 0.0));
  w.write_particles(make_particles(0, 0.0, 3));
  EXPECT_EQ(run_reader_process(h5, 1, 1), 0);
  w.write_fields(make_fields(a, 10, 1.0));
  EXPECT_EQ(run_reader_process(h5, 2, 1), 0);

  // and in this process too, read-only, while the writer is open
  const hid_t file = H5Fopen(h5.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
  ASSERT_GE(file, 0);
  expect_fields_group(file, a, make_fields(a, 10, 1.0));
  EXPECT_GE(H5Fclose(file), 0);
  w.close();
}

}  // namespace
