// Run output: DIR/run.h5 (HDF5 C API, serial) and DIR/run.xdmf (XDMF 3 for ParaView).
// See output.hpp for the layout contract.
#include "output.hpp"

#include <hdf5.h>

#include <algorithm>
#include <cstring>
#include <charconv>
#include <cstdlib>
#include <cstdio>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <system_error>
#include <utility>

namespace coord {
namespace {

namespace fs = std::filesystem;

// ---- HDF5 error handling ----------------------------------------------------------------------

// The API-level description and the most specific description on HDF5's default error stack,
// e.g. "H5Fcreate: unable to create file (unable to open file: name = ..., errno = 2, ...)".
std::string hdf5_error_detail() {
  struct Walk {
    std::string api, deepest;
  } walk;
  H5Ewalk2(
      H5E_DEFAULT, H5E_WALK_DOWNWARD,
      [](unsigned n, const H5E_error2_t* err, void* data) -> herr_t {
        auto* w = static_cast<Walk*>(data);
        std::string text = std::string(err->func_name ? err->func_name : "?") + ": " + (err->desc ? err->desc : "");
        if (n == 0) w->api = text;
        w->deepest = std::move(text);
        return 0;
      },
      &walk);
  H5Eclear2(H5E_DEFAULT);
  if (walk.api.empty()) return {};
  if (walk.deepest == walk.api) return walk.api;
  return walk.api + " (" + walk.deepest + ")";
}

[[noreturn]] void fail(const fs::path& file, const std::string& what) {
  std::string msg = file.string() + ": " + what;
  const std::string detail = hdf5_error_detail();
  if (!detail.empty()) msg += ": " + detail;
  throw OutputError(msg);
}

// Owns one hid_t and closes it with the matching H5?close.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& o) noexcept : id_(std::exchange(o.id_, H5I_INVALID_HID)), closer_(o.closer_) {}
  Handle& operator=(Handle&& o) noexcept {
    if (this != &o) {
      reset();
      id_ = std::exchange(o.id_, H5I_INVALID_HID);
      closer_ = o.closer_;
    }
    return *this;
  }
  ~Handle() { reset(); }
  hid_t get() const { return id_; }
  // Closes now; returns the close status (>= 0 on success, also when nothing was open).
  herr_t reset() {
    herr_t status = 0;
    if (id_ >= 0 && closer_) status = closer_(id_);
    id_ = H5I_INVALID_HID;
    return status;
  }

 private:
  hid_t id_ = H5I_INVALID_HID;
  Closer closer_ = nullptr;
};

// ---- small formatting helpers ----------------------------------------------------------------

std::string step_name(std::int64_t step) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%010lld", static_cast<long long>(step));
  return buf;
}

// Shortest text that reads back as the same double.
std::string num(double v) {
  char buf[64];
  auto [end, ec] = std::to_chars(buf, buf + sizeof buf, v);
  if (ec != std::errc{}) return "0";
  return std::string(buf, end);
}

std::string dims_text(std::initializer_list<std::uint64_t> dims) {
  std::string s;
  for (auto d : dims) {
    if (!s.empty()) s += ' ';
    s += std::to_string(d);
  }
  return s;
}

// ---- frame bookkeeping for run.xdmf -----------------------------------------------------------

struct FrameRecord {
  std::int64_t step = 0;
  double time = 0;
  std::uint64_t n = 0;  // particle count (particle frames)
  bool readings = false;  // the particle frame has agglomerate and wall_contact
};

}  // namespace

struct RunWriter::Impl {
  fs::path dir, h5_path, xdmf_path, xdmf_tmp_path;
  RunAttributes attributes;
  std::uint64_t cells = 0;
  Handle file;
  bool closed = false;
  std::vector<FrameRecord> field_frames, particle_frames;
  std::set<std::int64_t> field_steps, particle_steps;
  std::string field_grids_xml, particle_grids_xml;  // one <Grid> per frame, appended as written
  std::vector<std::string> notes;

  // ---- HDF5 pieces ----

  void check(herr_t status, const std::string& what) const {
    if (status < 0) fail(h5_path, what);
  }
  Handle checked(hid_t id, Handle::Closer closer, const std::string& what) const {
    if (id < 0) fail(h5_path, what);
    return Handle(id, closer);
  }

  void write_scalar_attr(hid_t obj, const char* name, hid_t file_type, hid_t mem_type, const void* value,
                         const std::string& where) const {
    const std::string what = std::string("writing attribute ") + name + " on " + where;
    Handle space = checked(H5Screate(H5S_SCALAR), H5Sclose, what);
    Handle attr = checked(H5Acreate2(obj, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose, what);
    check(H5Awrite(attr.get(), mem_type, value), what);
  }
  void write_double_attr(hid_t obj, const char* name, double v, const std::string& where) const {
    write_scalar_attr(obj, name, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &v, where);
  }
  void write_int64_attr(hid_t obj, const char* name, std::int64_t v, const std::string& where) const {
    write_scalar_attr(obj, name, H5T_STD_I64LE, H5T_NATIVE_INT64, &v, where);
  }

  void write_root_attributes() const {
    const hid_t root = file.get();
    const std::string where = "/";
    write_double_attr(root, "dx", attributes.dx, where);
    write_double_attr(root, "dt", attributes.dt, where);
    write_double_attr(root, "rho0", attributes.rho0, where);
    write_int64_attr(root, "dem_substeps", attributes.dem_substeps, where);
    write_int64_attr(root, "nx", attributes.nx, where);
    write_int64_attr(root, "ny", attributes.ny, where);
    write_int64_attr(root, "nz", attributes.nz, where);
    write_int64_attr(root, "centreline_axis", attributes.centreline_axis, where);
    for (const auto& [name, v] : {std::pair{"origin", &attributes.origin}, std::pair{"centreline_point", &attributes.centreline_point}}) {
      const std::string what = std::string("writing attribute ") + name + " on /";
      const hsize_t dims[1] = {3};
      Handle space = checked(H5Screate_simple(1, dims, nullptr), H5Sclose, what);
      Handle attr =
          checked(H5Acreate2(root, name, H5T_IEEE_F64LE, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose, what);
      check(H5Awrite(attr.get(), H5T_NATIVE_DOUBLE, v->data()), what);
    }
    {
      // Fixed-length, null-padded UTF-8 string (h5py reads it as bytes; size >= 1 is required).
      const std::string what = "writing attribute scene on /";
      const std::string& text = attributes.scene_text;
      Handle type = checked(H5Tcopy(H5T_C_S1), H5Tclose, what);
      check(H5Tset_size(type.get(), text.empty() ? 1 : text.size()), what);
      check(H5Tset_strpad(type.get(), H5T_STR_NULLPAD), what);
      check(H5Tset_cset(type.get(), H5T_CSET_UTF8), what);
      Handle space = checked(H5Screate(H5S_SCALAR), H5Sclose, what);
      Handle attr =
          checked(H5Acreate2(root, "scene", type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose, what);
      const char zero = '\0';
      check(H5Awrite(attr.get(), type.get(), text.empty() ? &zero : text.data()), what);
    }
  }

  // One contiguous dataset, one H5Dwrite.
  void write_dataset(hid_t group, const std::string& group_path, const char* name, std::initializer_list<hsize_t> dims,
                     hid_t file_type, hid_t mem_type, const void* data) const {
    const std::string what = "writing dataset " + group_path + "/" + name;
    std::vector<hsize_t> d(dims);
    hsize_t count = 1;
    for (auto x : d) count *= x;
    Handle space = checked(H5Screate_simple(static_cast<int>(d.size()), d.data(), nullptr), H5Sclose, what);
    Handle dset =
        checked(H5Dcreate2(group, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Dclose, what);
    if (count > 0) check(H5Dwrite(dset.get(), mem_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data), what);
  }

  Handle create_step_group(const std::string& path, const FrameRecord& rec) const {
    Handle g = checked(H5Gcreate2(file.get(), path.c_str(), H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
                       "creating group " + path);
    write_int64_attr(g.get(), "step", rec.step, path);
    write_double_attr(g.get(), "time", rec.time, path);
    return g;
  }

  void flush() const { check(H5Fflush(file.get(), H5F_SCOPE_GLOBAL), "flushing"); }

  void require_open(const char* what) const {
    if (closed)
      throw std::logic_error(std::string("RunWriter::") + what + ": " + h5_path.string() + " is already closed");
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);  // per thread in thread-safe HDF5 builds
  }

  // ---- run.xdmf ----

  std::string field_grid_xml(const FrameRecord& rec) const {
    const auto nx = static_cast<std::uint64_t>(attributes.nx);
    const auto ny = static_cast<std::uint64_t>(attributes.ny);
    const auto nz = static_cast<std::uint64_t>(attributes.nz);
    const std::string name = step_name(rec.step);
    const std::string h5 = "run.h5:/fields/" + name + "/";
    const std::string cell_dims = dims_text({nz, ny, nx});
    const std::string vec_dims = dims_text({nz, ny, nx, 3});
    const auto& o = attributes.origin;
    const std::string dx = num(attributes.dx);
    std::ostringstream s;
    s << "      <Grid Name=\"fields_" << name << "\" GridType=\"Uniform\">\n"
      << "        <Time Value=\"" << num(rec.time) << "\"/>\n"
      << "        <Topology TopologyType=\"3DCoRectMesh\" Dimensions=\"" << dims_text({nz + 1, ny + 1, nx + 1})
      << "\"/>\n"
      << "        <Geometry GeometryType=\"ORIGIN_DXDYDZ\">\n"
      << "          <DataItem Name=\"Origin\" Dimensions=\"3\" NumberType=\"Float\" "
         "Precision=\"8\" Format=\"XML\">"
      << num(o[2]) << ' ' << num(o[1]) << ' ' << num(o[0]) << "</DataItem>\n"
      << "          <DataItem Name=\"Spacing\" Dimensions=\"3\" NumberType=\"Float\" "
         "Precision=\"8\" Format=\"XML\">"
      << dx << ' ' << dx << ' ' << dx << "</DataItem>\n"
      << "        </Geometry>\n";
    auto attr = [&](const char* aname, const char* type, const std::string& dims) {
      s << "        <Attribute Name=\"" << aname << "\" AttributeType=\"" << type << "\" Center=\"Cell\">\n"
        << "          <DataItem Dimensions=\"" << dims << "\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">"
        << h5 << aname << "</DataItem>\n"
        << "        </Attribute>\n";
    };
    attr("density", "Scalar", cell_dims);
    attr("velocity", "Vector", vec_dims);
    attr("solid_fraction", "Scalar", cell_dims);
    s << "      </Grid>\n";
    return s.str();
  }

  static std::string particle_grid_xml(const FrameRecord& rec) {
    const std::string name = step_name(rec.step);
    const std::string h5 = "run.h5:/particles/" + name + "/";
    const std::string n = std::to_string(rec.n);
    const std::string n3 = dims_text({rec.n, 3});
    std::ostringstream s;
    s << "      <Grid Name=\"particles_" << name << "\" GridType=\"Uniform\">\n"
      << "        <Time Value=\"" << num(rec.time) << "\"/>\n"
      << "        <Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << n << "\" NodesPerElement=\"1\"/>\n"
      << "        <Geometry GeometryType=\"XYZ\">\n"
      << "          <DataItem Dimensions=\"" << n3 << "\" NumberType=\"Float\" Precision=\"8\" Format=\"HDF\">" << h5
      << "position</DataItem>\n"
      << "        </Geometry>\n";
    auto attr = [&](const char* aname, const char* type, const std::string& dims, const char* number_type,
                    int precision = 8) {
      s << "        <Attribute Name=\"" << aname << "\" AttributeType=\"" << type << "\" Center=\"Node\">\n"
        << "          <DataItem Dimensions=\"" << dims << "\" NumberType=\"" << number_type
        << "\" Precision=\"" << precision << "\" Format=\"HDF\">" << h5 << aname << "</DataItem>\n"
        << "        </Attribute>\n";
    };
    attr("id", "Scalar", n, "Int");
    attr("radius", "Scalar", n, "Float");
    attr("velocity", "Vector", n3, "Float");
    attr("angular_velocity", "Vector", n3, "Float");
    attr("hydro_force", "Vector", n3, "Float");
    attr("hydro_torque", "Vector", n3, "Float");
    attr("contact_force", "Vector", n3, "Float");
    if (rec.readings) {
      attr("agglomerate", "Scalar", n, "Int");
      attr("wall_contact", "Scalar", n, "UChar", 1);
    }
    s << "      </Grid>\n";
    return s.str();
  }

  void write_xdmf() const {
    std::string text =
        "<?xml version=\"1.0\" ?>\n"
        "<!DOCTYPE Xdmf SYSTEM \"Xdmf.dtd\" []>\n"
        "<Xdmf Version=\"3.0\" xmlns:xi=\"http://www.w3.org/2001/XInclude\">\n"
        "  <Domain>\n";
    if (!field_frames.empty()) {
      text += "    <Grid Name=\"fields\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
      text += field_grids_xml;
      text += "    </Grid>\n";
    }
    if (!particle_grids_xml.empty()) {
      text += "    <Grid Name=\"particles\" GridType=\"Collection\" CollectionType=\"Temporal\">\n";
      text += particle_grids_xml;
      text += "    </Grid>\n";
    }
    text += "  </Domain>\n</Xdmf>\n";

    {
      std::ofstream out(xdmf_tmp_path, std::ios::binary | std::ios::trunc);
      if (!out) throw OutputError(xdmf_tmp_path.string() + ": cannot open for writing");
      out.write(text.data(), static_cast<std::streamsize>(text.size()));
      out.flush();
      if (!out) throw OutputError(xdmf_tmp_path.string() + ": write failed");
    }
    std::error_code ec;
    fs::rename(xdmf_tmp_path, xdmf_path, ec);
    if (ec)
      throw OutputError(xdmf_path.string() + ": cannot rename " + xdmf_tmp_path.string() + " to it: " + ec.message());
  }
};

RunWriter::RunWriter(const fs::path& dir, const RunAttributes& attributes) : impl_(std::make_unique<Impl>()) {
  Impl& m = *impl_;
  const bool no_grid = attributes.nx == 0 && attributes.ny == 0 && attributes.nz == 0;
  const bool grid = attributes.nx > 0 && attributes.ny > 0 && attributes.nz > 0;
  if (!no_grid && !grid)
    throw std::invalid_argument("RunWriter: nx, ny, nz must be all positive or all zero, got " +
                                std::to_string(attributes.nx) + ", " + std::to_string(attributes.ny) + ", " +
                                std::to_string(attributes.nz));
  m.dir = dir;
  m.h5_path = dir / "run.h5";
  m.xdmf_path = dir / "run.xdmf";
  m.xdmf_tmp_path = dir / "run.xdmf.tmp";
  m.attributes = attributes;
  m.cells = static_cast<std::uint64_t>(attributes.nx) * static_cast<std::uint64_t>(attributes.ny) *
            static_cast<std::uint64_t>(attributes.nz);

  {
    std::error_code ec;
    fs::create_directories(dir, ec);
    if (ec) throw OutputError(dir.string() + ": cannot create output directory: " + ec.message());
    if (!fs::is_directory(dir, ec))
      throw OutputError(dir.string() + ": cannot create output directory: not a directory");
  }

  // Errors are reported through OutputError; HDF5's own stack printing would only add noise.
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);

  Handle fapl = m.checked(H5Pcreate(H5P_FILE_ACCESS), H5Pclose, "creating file access list");
  // 1.8 object format: readable by every HDF5 >= 1.8 (h5py, ParaView) and lets the scene
  // attribute grow past the 64 KiB object-header limit of the earliest format.
  m.check(H5Pset_libver_bounds(fapl.get(), H5F_LIBVER_V18, H5F_LIBVER_V18), "setting library version bounds");
  // HDF5's default file locking stays on: it keeps a second writer from truncating a running
  // run's file. Another process reads the file during the run with HDF5_USE_FILE_LOCKING=FALSE
  // in its environment (every frame is flushed, so what it sees after a flush is complete).
  m.file =
      m.checked(H5Fcreate(m.h5_path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, fapl.get()), H5Fclose, "cannot create file");
  m.write_root_attributes();
  m.checked(H5Gcreate2(m.file.get(), "/fields", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
            "creating group /fields");
  m.checked(H5Gcreate2(m.file.get(), "/particles", H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT), H5Gclose,
            "creating group /particles");
  m.flush();
  m.write_xdmf();
}

namespace {

// Steps of the groups under `group` (names are 10-digit step numbers), ascending.
std::vector<std::int64_t> list_steps(hid_t file, const char* group) {
  std::vector<std::int64_t> steps;
  H5G_info_t info;
  Handle g(H5Gopen2(file, group, H5P_DEFAULT), H5Gclose);
  if (g.get() < 0 || H5Gget_info(g.get(), &info) < 0) return steps;
  for (hsize_t k = 0; k < info.nlinks; ++k) {
    char name[64] = {0};
    if (H5Lget_name_by_idx(g.get(), ".", H5_INDEX_NAME, H5_ITER_INC, k, name, sizeof name, H5P_DEFAULT) <= 0) continue;
    char* end = nullptr;
    const long long v = std::strtoll(name, &end, 10);
    if (end && *end == '\0' && v >= 0) steps.push_back(v);
  }
  std::sort(steps.begin(), steps.end());
  return steps;
}

double read_time_attr(hid_t obj) {
  double t = 0;
  Handle a(H5Aopen(obj, "time", H5P_DEFAULT), H5Aclose);
  if (a.get() >= 0) H5Aread(a.get(), H5T_NATIVE_DOUBLE, &t);
  return t;
}

std::uint64_t dataset_rows(hid_t group, const char* name) {
  Handle d(H5Dopen2(group, name, H5P_DEFAULT), H5Dclose);
  if (d.get() < 0) return 0;
  Handle sp(H5Dget_space(d.get()), H5Sclose);
  hsize_t dims[2] = {0, 0};
  if (sp.get() < 0 || H5Sget_simple_extent_dims(sp.get(), dims, nullptr) < 1) return 0;
  return dims[0];
}

}  // namespace

RunFileIdentity read_run_identity(const fs::path& dir) {
  RunFileIdentity id;
  const fs::path h5 = dir / "run.h5";
  std::error_code ec;
  id.exists = fs::is_regular_file(h5, ec);
  if (!id.exists) return id;
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  Handle file(H5Fopen(h5.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (file.get() < 0) return id;
  Handle attr(H5Aopen(file.get(), "scene", H5P_DEFAULT), H5Aclose);
  if (attr.get() < 0) return id;
  Handle type(H5Aget_type(attr.get()), H5Tclose);
  if (type.get() < 0 || H5Tget_class(type.get()) != H5T_STRING || H5Tis_variable_str(type.get()) > 0) return id;
  const std::size_t size = H5Tget_size(type.get());
  std::string text(size, '\0');
  if (size == 0 || H5Aread(attr.get(), type.get(), text.data()) < 0) return id;
  text.resize(std::strlen(text.c_str()));  // null-padded
  id.readable = true;
  id.scene_text = std::move(text);
  return id;
}

RunWriter::RunWriter(const fs::path& dir, const RunAttributes& attributes, std::int64_t keep_through_step)
    : impl_(nullptr) {
  const fs::path h5 = dir / "run.h5", old = dir / "run.h5.before-resume";
  std::error_code ec;
  const bool had_file = fs::exists(h5, ec);
  if (had_file) {
    fs::rename(h5, old, ec);
    if (ec) throw OutputError(h5.string() + ": cannot rename to " + old.string() + ": " + ec.message());
  }
  RunWriter fresh(dir, attributes);
  impl_ = std::move(fresh.impl_);
  Impl& m = *impl_;
  if (!had_file) {
    m.notes.push_back(h5.string() + " was missing: it holds only the frames after step " +
                      std::to_string(keep_through_step));
    return;
  }
  H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  Handle src(H5Fopen(old.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (src.get() < 0) {
    fs::rename(old, dir / "run.h5.unreadable", ec);
    m.notes.push_back(h5.string() +
                      " could not be read (kept as run.h5.unreadable): the new file holds only "
                      "the frames after step " +
                      std::to_string(keep_through_step));
    return;
  }
  for (const bool fields : {true, false}) {
    const char* group = fields ? "/fields" : "/particles";
    for (const std::int64_t step : list_steps(src.get(), group)) {
      if (step > keep_through_step) continue;
      const std::string path = std::string(group) + "/" + step_name(step);
      m.check(H5Ocopy(src.get(), path.c_str(), m.file.get(), path.c_str(), H5P_DEFAULT, H5P_DEFAULT),
              "copying " + path + " from " + old.string());
      Handle g = m.checked(H5Gopen2(m.file.get(), path.c_str(), H5P_DEFAULT), H5Gclose, "opening " + path);
      FrameRecord rec{step, read_time_attr(g.get()), fields ? 0 : dataset_rows(g.get(), "id"),
                      !fields && H5Lexists(g.get(), "agglomerate", H5P_DEFAULT) > 0};
      if (fields) {
        m.field_steps.insert(step);
        m.field_frames.push_back(rec);
        m.field_grids_xml += m.field_grid_xml(rec);
      } else {
        m.particle_steps.insert(step);
        m.particle_frames.push_back(rec);
        if (rec.n > 0) m.particle_grids_xml += Impl::particle_grid_xml(rec);
      }
    }
  }
  src.reset();
  m.flush();
  m.write_xdmf();
  fs::remove(old, ec);
}

const std::vector<std::string>& RunWriter::notes() const { return impl_->notes; }

RunWriter::~RunWriter() {
  try {
    close();
  } catch (...) {
    // never throws
  }
}

void RunWriter::write_fields(const FieldFrame& frame) {
  Impl& m = *impl_;
  m.require_open("write_fields");
  const std::string where = "RunWriter::write_fields (step " + std::to_string(frame.step) + "): ";
  if (m.cells == 0) throw std::invalid_argument(where + "the run has no fluid grid (nx = ny = nz = 0)");
  if (frame.step < 0) throw std::invalid_argument(where + "negative step");
  if (frame.density.size() != m.cells)
    throw std::invalid_argument(where + "density has " + std::to_string(frame.density.size()) +
                                " values, expected nx*ny*nz = " + std::to_string(m.cells));
  if (frame.velocity.size() != 3 * m.cells)
    throw std::invalid_argument(where + "velocity has " + std::to_string(frame.velocity.size()) +
                                " values, expected 3*nx*ny*nz = " + std::to_string(3 * m.cells));
  if (frame.solid_fraction.size() != m.cells)
    throw std::invalid_argument(where + "solid_fraction has " + std::to_string(frame.solid_fraction.size()) +
                                " values, expected nx*ny*nz = " + std::to_string(m.cells));
  if (m.field_steps.count(frame.step))
    throw std::invalid_argument(where + "a field frame for this step was already written");

  const FrameRecord rec{frame.step, frame.time, 0};
  const std::string path = "/fields/" + step_name(frame.step);
  const auto nx = static_cast<hsize_t>(m.attributes.nx);
  const auto ny = static_cast<hsize_t>(m.attributes.ny);
  const auto nz = static_cast<hsize_t>(m.attributes.nz);
  {
    Handle g = m.create_step_group(path, rec);
    m.write_dataset(g.get(), path, "density", {nz, ny, nx}, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, frame.density.data());
    m.write_dataset(g.get(), path, "velocity", {nz, ny, nx, 3}, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                    frame.velocity.data());
    m.write_dataset(g.get(), path, "solid_fraction", {nz, ny, nx}, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE,
                    frame.solid_fraction.data());
  }
  m.flush();
  m.field_steps.insert(frame.step);
  m.field_frames.push_back(rec);
  m.field_grids_xml += m.field_grid_xml(rec);
  m.write_xdmf();
}

void RunWriter::write_particles(const ParticleFrame& frame) {
  Impl& m = *impl_;
  m.require_open("write_particles");
  const std::string where = "RunWriter::write_particles (step " + std::to_string(frame.step) + "): ";
  if (frame.step < 0) throw std::invalid_argument(where + "negative step");
  const std::size_t n = frame.id.size();
  auto require = [&](const std::vector<double>& v, const char* name, std::size_t per) {
    if (v.size() != per * n)
      throw std::invalid_argument(where + name + " has " + std::to_string(v.size()) + " values, expected " +
                                  (per == 1 ? "" : "3*") + "id.size() = " + std::to_string(per * n));
  };
  require(frame.radius, "radius", 1);
  require(frame.position, "position", 3);
  require(frame.velocity, "velocity", 3);
  require(frame.angular_velocity, "angular_velocity", 3);
  require(frame.hydro_force, "hydro_force", 3);
  require(frame.hydro_torque, "hydro_torque", 3);
  require(frame.contact_force, "contact_force", 3);
  const bool readings = !frame.agglomerate.empty() || !frame.wall_contact.empty();
  if (readings && (frame.agglomerate.size() != n || frame.wall_contact.size() != n || frame.contact_pairs.size() % 2))
    throw std::invalid_argument(where +
                                "agglomerate and wall_contact must both have id.size() values, or neither; "
                                "contact_pairs [M][2]");
  if (m.particle_steps.count(frame.step))
    throw std::invalid_argument(where + "a particle frame for this step was already written");

  const FrameRecord rec{frame.step, frame.time, static_cast<std::uint64_t>(n), readings};
  const std::string path = "/particles/" + step_name(frame.step);
  const auto N = static_cast<hsize_t>(n);
  {
    Handle g = m.create_step_group(path, rec);
    m.write_dataset(g.get(), path, "id", {N}, H5T_STD_I64LE, H5T_NATIVE_INT64, frame.id.data());
    m.write_dataset(g.get(), path, "radius", {N}, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, frame.radius.data());
    const std::pair<const char*, const std::vector<double>*> vectors[] = {{"position", &frame.position},
                                                                          {"velocity", &frame.velocity},
                                                                          {"angular_velocity", &frame.angular_velocity},
                                                                          {"hydro_force", &frame.hydro_force},
                                                                          {"hydro_torque", &frame.hydro_torque},
                                                                          {"contact_force", &frame.contact_force}};
    for (const auto& [name, v] : vectors)
      m.write_dataset(g.get(), path, name, {N, 3}, H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, v->data());
    if (readings) {
      m.write_dataset(g.get(), path, "agglomerate", {N}, H5T_STD_I64LE, H5T_NATIVE_INT64, frame.agglomerate.data());
      m.write_dataset(g.get(), path, "wall_contact", {N}, H5T_STD_U8LE, H5T_NATIVE_UINT8, frame.wall_contact.data());
      m.write_dataset(g.get(), path, "contact_pairs", {hsize_t(frame.contact_pairs.size() / 2), 2}, H5T_STD_I64LE,
                      H5T_NATIVE_INT64, frame.contact_pairs.data());
    }
  }
  m.flush();
  m.particle_steps.insert(frame.step);
  m.particle_frames.push_back(rec);
  // A frame without particles stays in run.h5 but not in run.xdmf: XDMF readers reject
  // zero-sized HDF data items.
  if (n > 0) m.particle_grids_xml += Impl::particle_grid_xml(rec);
  m.write_xdmf();
}

void RunWriter::close() {
  if (!impl_ || impl_->closed) return;
  Impl& m = *impl_;
  m.closed = true;
  if (m.file.get() >= 0) {
    const herr_t status = m.file.reset();
    if (status < 0) fail(m.h5_path, "closing file");
  }
}

}  // namespace coord
