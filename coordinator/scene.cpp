#include "scene.hpp"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <iomanip>
#include <numbers>
#include <sstream>
#include <unordered_map>

#include "duct.hpp"
#include "fluid/fluid.hpp"

namespace coord {

namespace gp = google::protobuf;
namespace sc = lbmdem::scene;

namespace {

// Collects text-format parse errors with their line and column.
class Collector : public gp::io::ErrorCollector {
 public:
  explicit Collector(std::string file) : file_(std::move(file)) {}
  void AddError(int line, gp::io::ColumnNumber column, const std::string& message) override {
    if (first_.empty())
      first_ = file_ + ":" + std::to_string(line + 1) + ":" + std::to_string(column + 1) + ": " + message;
  }
  void AddWarning(int, gp::io::ColumnNumber, const std::string&) override {}
  const std::string& first() const { return first_; }

 private:
  std::string file_;
  std::string first_;
};

// Where a message sits in the scene file, for errors naming file, line and field.
class Where {
 public:
  Where(const std::string* file, const gp::TextFormat::ParseInfoTree* tree, const gp::Descriptor* desc,
        std::string path, int line)
      : file_(file), tree_(tree), desc_(desc), path_(std::move(path)), line_(line) {}

  Where child(const char* field, int index = -1) const {
    const gp::FieldDescriptor* fd = desc_->FindFieldByName(field);
    const gp::TextFormat::ParseInfoTree* sub = nullptr;
    int line = line_;
    if (tree_ && fd) {
      const int at = slot(fd, index);
      sub = tree_->GetTreeForNested(fd, at);
      const auto loc = tree_->GetLocation(fd, at);
      if (loc.line >= 0) line = loc.line + 1;
    }
    std::string p = path_.empty() ? field : path_ + "." + field;
    if (index >= 0) {  // appended piecewise: GCC 12 warns falsely (-Wrestrict) on "[" + std::string
      p += '[';
      p += std::to_string(index);
      p += ']';
    }
    return Where(file_, sub, fd ? fd->message_type() : nullptr, p, line);
  }

  int line_of(const char* field, int index = -1) const {
    if (!tree_ || !desc_) return line_;
    const gp::FieldDescriptor* fd = desc_->FindFieldByName(field);
    if (!fd) return line_;
    const auto loc = tree_->GetLocation(fd, slot(fd, index));
    return loc.line >= 0 ? loc.line + 1 : line_;
  }

  std::string name(const char* field) const { return path_.empty() ? field : path_ + "." + field; }

  [[noreturn]] void fail(const char* field, const std::string& what, int index = -1) const {
    throw InputError(*file_ + ":" + std::to_string(line_of(field, index)) + ": " + name(field) + ": " + what);
  }
  [[noreturn]] void fail_here(const std::string& what) const {
    throw InputError(*file_ + ":" + std::to_string(line_) + ": " + path_ + ": " + what);
  }
  int line() const { return line_; }

 private:
  // The parse tree wants index -1 for singular fields and >= 0 for repeated ones (it aborts
  // otherwise); a repeated field named without an index points at its first entry.
  static int slot(const gp::FieldDescriptor* fd, int index) { return fd->is_repeated() ? std::max(index, 0) : -1; }

  const std::string* file_;
  const gp::TextFormat::ParseInfoTree* tree_;
  const gp::Descriptor* desc_;
  std::string path_;
  int line_;
};

std::string num(double v) {
  std::ostringstream s;
  s << std::setprecision(6) << v;
  return s.str();
}

void require_positive(const Where& w, const char* field, bool present, double v, const char* unit) {
  if (!present) w.fail(field, std::string("missing (required), in ") + unit);
  if (!std::isfinite(v) || v <= 0) w.fail(field, "must be > 0 " + std::string(unit) + ", got " + num(v));
}

std::array<double, 3> arr(const sc::Vec3& v) { return {v.x(), v.y(), v.z()}; }

void require_finite(const Where& w, const char* field, const sc::Vec3& v) {
  for (double c : {v.x(), v.y(), v.z()})
    if (!std::isfinite(c)) w.fail(field, "must be finite");
}

constexpr double kCs = 0.57735026918962576;  // lattice speed of sound 1/sqrt(3)
constexpr const char* kAxis[3] = {"x", "y", "z"};



// Largest expected velocity of a body-force driven flow from the exact steady solution
// (plane channel or rectangular duct, physics.md section 2). 0 when no estimate applies.
void estimate_flow(ResolvedScene& s) {
  FluidLattice& f = s.fluid;
  const auto& G = f.pressure_gradient;
  // A force along a walled axis drives no steady through-flow (the walls hold it with a pressure
  // gradient): the estimate takes the largest component along a periodic axis.
  int axis = -1;
  double gmag = 0;
  bool walled_force = false;
  for (int a = 0; a < 3; ++a) {
    if (!s.periodic[a]) {
      walled_force = walled_force || G[a] != 0;
      continue;
    }
    if (std::abs(G[a]) > gmag) { gmag = std::abs(G[a]); axis = a; }
  }
  if (axis < 0 || gmag == 0) {
    f.flow_estimate = walled_force ? "the driving force points at walls only: no through-flow, no estimate"
                                   : "no driving force";
    return;
  }
  const double mu = f.rho0 * f.nu;
  std::vector<double> widths;
  for (int a = 0; a < 3; ++a)
    if (a != axis && !s.periodic[a]) widths.push_back(s.size[a]);
  if (widths.empty() && s.scene.has_particles() && s.scene.particles().particle_size() > 0) {
    f.flow_estimate = "periodic in every direction, resisted by the particles only: no estimate";
    return;
  }
  if (widths.empty()) {
    f.flow_estimate = "periodic in every direction: the flow accelerates without bound";
    s.warnings.push_back("the body force drives a flow with no wall across it: it accelerates without bound "
                         "until an instability; add walls or particles");
    return;
  }
  if (widths.size() == 1) {
    f.expected_max_velocity = gmag * widths[0] * widths[0] / (8 * mu);
    f.flow_estimate = "plane channel of height " + num(widths[0]) + " m";
  } else {
    const double a = 0.5 * std::min(widths[0], widths[1]), b = 0.5 * std::max(widths[0], widths[1]);
    f.expected_max_velocity = duct_velocity(0, 0, a, b, gmag / mu);
    f.flow_estimate = "rectangular duct " + num(2 * a) + " x " + num(2 * b) + " m";
  }
  if (!f.solid.empty()) f.flow_estimate += " (obstacles ignored: an upper bound)";
}

sc::Scene parse_text(const std::string& text, const std::string& file, gp::TextFormat::ParseInfoTree* tree) {
  sc::Scene scene;
  gp::TextFormat::Parser parser;
  Collector errors(file);
  parser.RecordErrorsTo(&errors);
  parser.WriteLocationsTo(tree);
  parser.AllowUnknownField(false);
  if (!parser.ParseFromString(text, &scene))
    throw InputError(errors.first().empty() ? file + ": not a valid scene" : errors.first());
  return scene;
}

}  // namespace

ResolvedScene parse_scene(const std::string& text, const std::string& file_label) {
  gp::TextFormat::ParseInfoTree tree;
  ResolvedScene r;
  r.file = file_label;
  r.text = text;
  r.scene = parse_text(text, file_label, &tree);
  const sc::Scene& s = r.scene;
  const Where root(&r.file, &tree, sc::Scene::descriptor(), "", 1);
  r.name = s.name().empty() ? file_label : s.name();

  // ---- domain ----
  if (!s.has_domain()) root.fail("domain", "missing (required): the simulation box");
  const Where wd = root.child("domain");
  if (!s.domain().has_size()) wd.fail("size", "missing (required): edge lengths of the box [m]");
  require_finite(wd, "origin", s.domain().origin());
  require_finite(wd, "size", s.domain().size());
  r.origin = arr(s.domain().origin());
  r.size = arr(s.domain().size());
  for (int a = 0; a < 3; ++a)
    if (r.size[a] <= 0) wd.child("size").fail(kAxis[a], "must be > 0 m, got " + num(r.size[a]));
  r.periodic = {s.domain().periodic_x(), s.domain().periodic_y(), s.domain().periodic_z()};
  require_finite(root, "gravity", s.gravity());
  r.gravity = arr(s.gravity());

  // ---- time ----
  if (!s.has_time()) root.fail("time", "missing (required): run length");
  const Where wt = root.child("time");
  const sc::Time& t = s.time();
  if (t.has_dem_substeps()) {
    if (t.dem_substeps() < 1 || t.dem_substeps() > 100000)
      wt.fail("dem_substeps", "must be in [1, 100000], got " + std::to_string(t.dem_substeps()));
    r.dem_substeps = t.dem_substeps();
  }
  if (t.has_server_timeout()) {
    if (!(t.server_timeout() >= kShortestServerTimeout && t.server_timeout() <= kLongestServerTimeout))
      wt.fail("server_timeout", "must be in [" + num(kShortestServerTimeout) + ", " + num(kLongestServerTimeout) +
                                    "] s, got " + num(t.server_timeout()));
    r.server_timeout = t.server_timeout();
  }

  // ---- fluid ----
  r.has_fluid = s.has_fluid();
  if (r.has_fluid) {
    const Where wf = root.child("fluid");
    const sc::Fluid& fl = s.fluid();
    FluidLattice& f = r.fluid;
    require_positive(wf, "density", fl.has_density(), fl.density(), "kg/m^3");
    require_positive(wf, "kinematic_viscosity", fl.has_kinematic_viscosity(), fl.kinematic_viscosity(), "m^2/s");
    require_positive(wf, "dx", fl.has_dx(), fl.dx(), "m");
    f.rho0 = fl.density();
    f.nu = fl.kinematic_viscosity();
    f.dx = fl.dx();
    switch (fl.time_step_case()) {
      case sc::Fluid::kDt:
        require_positive(wf, "dt", true, fl.dt(), "s");
        f.dt = fl.dt();
        f.nu_lattice = f.nu * f.dt / (f.dx * f.dx);
        f.tau = 0.5 + 3 * f.nu_lattice;
        break;
      case sc::Fluid::kTau:
        if (!(fl.tau() > 0.5) || !std::isfinite(fl.tau()))
          wf.fail("tau", "must be > 1/2 (BGK is unstable at tau <= 1/2), got " + num(fl.tau()));
        f.tau = fl.tau();
        f.nu_lattice = (f.tau - 0.5) / 3;
        f.dt = f.nu_lattice * f.dx * f.dx / f.nu;
        break;
      default:
        wf.fail("dt", "missing (required): give the LBM step `dt` [s] or the relaxation time `tau`");
    }
    if (f.tau <= 0.5 + 1e-12)
      wf.fail(fl.time_step_case() == sc::Fluid::kDt ? "dt" : "tau",
              "gives tau = " + num(f.tau) + "; BGK needs tau > 1/2 (raise dt or the viscosity)");
    if (f.tau < 0.51)
      r.warnings.push_back("tau = " + num(f.tau) + " is close to 1/2: stable only at very low lattice velocity");
    if (f.tau > 2)
      r.warnings.push_back("tau = " + num(f.tau) + " > 2: half-way bounce-back walls move with tau (physics.md "
                           "section 2); expect a wall-slip error of order (tau - 1/2)^2 / H^2");
    // Lattice size.
    int* n[3] = {&f.nx, &f.ny, &f.nz};
    for (int a = 0; a < 3; ++a) {
      const double cells = r.size[a] / f.dx;
      const double rounded = std::round(cells);
      if (std::abs(cells - rounded) > 1e-6 || rounded < 1)
        wd.child("size").fail(kAxis[a], "is " + num(cells) + " cells of dx = " + num(f.dx) +
                                              " m; it must be a whole number of cells");
      if (rounded > 1e5) wd.child("size").fail(kAxis[a], "is " + num(rounded) + " cells; at most 100000");
      *n[a] = int(rounded);
    }
    const double mem = fluid_memory_estimate(f);
    if (mem > 16e9)
      wd.fail("size", "needs about " + num(mem / 1e9) + " GB for the lattice (" + std::to_string(f.cells()) +
                          " cells); this machine allows 16 GB for it");
    require_finite(wf, "pressure_gradient", fl.pressure_gradient());
    f.pressure_gradient = arr(fl.pressure_gradient());
    for (int a = 0; a < 3; ++a) f.body_force[a] = f.pressure_gradient[a] * f.dt * f.dt / (f.rho0 * f.dx);
    require_finite(wf, "initial_velocity", fl.initial_velocity());
    for (int a = 0; a < 3; ++a) f.initial_velocity[a] = arr(fl.initial_velocity())[a] * f.dt / f.dx;
    // Text format takes an enum's number as well as its name, and proto3 keeps numbers that
    // have no name: refuse those rather than fall back to a default.
    if (!sc::Fluid::Precision_IsValid(fl.precision()))
      wf.fail("precision", "has no value " + std::to_string(fl.precision()) + ": use DOUBLE or FLOAT");
    if (!sc::Fluid::SolidFraction_IsValid(fl.solid_fraction()))
      wf.fail("solid_fraction", "has no value " + std::to_string(fl.solid_fraction()) +
                                    ": use LINEAR, SAMPLING or PLAIN");
    f.precision = fl.precision() == sc::Fluid::FLOAT ? "float" : "double";
    f.solid_fraction = fl.solid_fraction() == sc::Fluid::SAMPLING ? "sampling"
                       : fl.solid_fraction() == sc::Fluid::PLAIN  ? "plain"
                                                                  : "linear";
    if (fl.has_sampling_points()) {
      if (fl.sampling_points() < 2 || fl.sampling_points() > 32)
        wf.fail("sampling_points", "must be in [2, 32], got " + std::to_string(fl.sampling_points()));
      f.sampling_points = fl.sampling_points();
    }
    if (fl.threads() < 0) wf.fail("threads", "must be >= 0 (0 = all cores)");
    f.threads = fl.threads();
    // Obstacles.
    for (int i = 0; i < s.domain().obstacles_size(); ++i) {
      const auto& ob = s.domain().obstacles(i);
      const Where wo = wd.child("obstacles", i);
      if (f.solid.empty()) f.solid.assign(std::size_t(f.cells()), 0);
      auto to_cells = [&](const sc::Vec3& p) {
        std::array<double, 3> c = arr(p);
        for (int a = 0; a < 3; ++a) c[a] = (c[a] - r.origin[a]) / f.dx;
        return c;
      };
      if (ob.has_box()) {
        require_finite(wo.child("box"), "lo", ob.box().lo());
        require_finite(wo.child("box"), "hi", ob.box().hi());
        const auto lo = arr(ob.box().lo()), hi = arr(ob.box().hi());
        for (int a = 0; a < 3; ++a)
          if (!(hi[a] > lo[a])) wo.child("box").fail("hi", "must exceed lo in every component");
        fluid::mark_solid_box(f.solid, f.nx, f.ny, f.nz, to_cells(ob.box().lo()), to_cells(ob.box().hi()));
      } else if (ob.has_half_space()) {
        require_finite(wo.child("half_space"), "point", ob.half_space().point());
        require_finite(wo.child("half_space"), "normal", ob.half_space().normal());
        const auto nrm = arr(ob.half_space().normal());
        if (std::hypot(nrm[0], nrm[1], nrm[2]) == 0) wo.child("half_space").fail("normal", "must not be zero");
        fluid::mark_solid_halfspace(f.solid, f.nx, f.ny, f.nz, to_cells(ob.half_space().point()), nrm);
      } else {
        wo.fail_here("an obstacle needs a shape: box { } or half_space { }");
      }
    }
    if (!f.solid.empty() && std::all_of(f.solid.begin(), f.solid.end(), [](auto v) { return v != 0; }))
      wd.fail("obstacles", "fill the whole box: no fluid cell is left");
    estimate_flow(r);
    const double u_lat = f.expected_max_velocity * f.dt / f.dx;
    if (u_lat >= 0.5 * kCs)  // Mach 0.5 (u* = 0.289): far outside the weakly compressible range
      wf.fail("pressure_gradient", "drives an expected peak velocity of " + num(f.expected_max_velocity) +
                                       " m/s = " + num(u_lat) + " in lattice units (Mach " + num(u_lat / kCs) +
                                       "); the lattice velocity must stay well below the speed of sound "
                                       "(keep it below 0.1; refine dt or dx)");
    if (u_lat > 0.1)
      r.warnings.push_back("expected peak lattice velocity " + num(u_lat) + " (Mach " + num(u_lat / kCs) +
                           ") is above 0.1: compressibility errors of a few per cent");
    r.dt = f.dt;
  } else {
    if (!t.has_dt()) wt.fail("dt", "missing: a scene without fluid needs the coupling step time.dt [s]");
    require_positive(wt, "dt", true, t.dt(), "s");
    r.dt = t.dt();
    if (s.domain().obstacles_size() > 0) wd.fail("obstacles", "obstacles are fluid-only; this scene has no fluid");
  }
  if (r.has_fluid && t.has_dt() && std::abs(t.dt() - r.dt) > 1e-9 * r.dt)
    wt.fail("dt", "conflicts with the LBM step " + num(r.dt) + " s of the fluid; leave it out");

  switch (t.length_case()) {
    case sc::Time::kSteps:
      if (t.steps() < 1) wt.fail("steps", "must be >= 1, got " + std::to_string(t.steps()));
      r.steps = t.steps();
      break;
    case sc::Time::kDuration:
      if (!(t.duration() > 0) || !std::isfinite(t.duration()))
        wt.fail("duration", "must be > 0 s, got " + num(t.duration()));
      {
        // In double: no overflow. At least one step, however short the duration.
        const double steps = std::max(1.0, std::ceil(t.duration() / r.dt - 1e-9));
        if (!(steps <= 1e12)) wt.fail("duration", "is " + num(steps) + " steps; too many (at most 1e12)");
        r.steps = std::int64_t(steps);
      }
      break;
    default:
      wt.fail("steps", "missing (required): give time.steps or time.duration");
  }

  // ---- particles ----
  const int np = s.has_particles() ? s.particles().particle_size() : 0;
  r.has_particles = np > 0;
  if (s.has_particles() && np == 0 && s.particles().wall_size() > 0)
    r.warnings.push_back("particles.wall given but no particles: walls ignored");
  if (r.has_particles) {
    const Where wp = root.child("particles");
    const sc::Particles& P = s.particles();
    if (r.has_fluid && s.domain().obstacles_size() > 0)
      wd.fail("obstacles", "particles do not see obstacles in this version; a scene cannot have both");
    auto& d = r.dem;
    if (!sc::Particles::ContactModel_IsValid(P.contact_model()))
      wp.fail("contact_model", "has no value " + std::to_string(P.contact_model()) +
                                   ": use LINEAR, HERTZ_MINDLIN or JKR");
    const bool linear = P.contact_model() == sc::Particles::LINEAR ||
                        P.contact_model() == sc::Particles::CONTACT_MODEL_UNSPECIFIED;
    const bool jkr = P.contact_model() == sc::Particles::JKR;
    d.set_contact_model(linear ? "linear" : jkr ? "jkr" : "hertz-mindlin");
    if (linear) {
      require_positive(wp, "normal_stiffness", P.has_normal_stiffness(), P.normal_stiffness(), "N/m");
      d.set_normal_stiffness(P.normal_stiffness());
      if (P.has_tangential_stiffness()) {
        require_positive(wp, "tangential_stiffness", true, P.tangential_stiffness(), "N/m");
        d.set_tangential_stiffness(P.tangential_stiffness());
      }
      for (const char* f : {"youngs_modulus", "poisson_ratio", "surface_energy", "wall_surface_energy"})
        if (P.GetReflection()->HasField(P, P.GetDescriptor()->FindFieldByName(f)))
          wp.fail(f, "is not used by the linear contact model; choose contact_model: JKR or HERTZ_MINDLIN");
    } else {
      require_positive(wp, "youngs_modulus", P.has_youngs_modulus(), P.youngs_modulus(), "Pa");
      d.set_youngs_modulus(P.youngs_modulus());
      const double nu_p = P.has_poisson_ratio() ? P.poisson_ratio() : 0.3;
      if (!(nu_p > -1 && nu_p <= 0.5)) wp.fail("poisson_ratio", "must be in (-1, 0.5], got " + num(nu_p));
      d.set_poisson_ratio(nu_p);
      if (P.has_normal_stiffness()) wp.fail("normal_stiffness", "is for the linear model; this model uses youngs_modulus");
      if (P.has_tangential_stiffness())
        wp.fail("tangential_stiffness", "is for the linear model; this model's tangential stiffness is Mindlin's "
                                        "8 G* a, from youngs_modulus and poisson_ratio");
    }
    if (jkr) {
      const double gamma = P.has_surface_energy() ? P.surface_energy() : 0.0;
      if (!(gamma >= 0) || !std::isfinite(gamma)) wp.fail("surface_energy", "must be >= 0 J/m^2, got " + num(gamma));
      d.set_surface_energy(gamma);
      const double angle = P.has_critical_rolling_angle() ? P.critical_rolling_angle() : 0.01;
      if (!(angle >= 0) || !std::isfinite(angle))
        wp.fail("critical_rolling_angle", "must be >= 0 rad, got " + num(angle));
      d.set_critical_rolling_angle(angle);
      if (P.has_wall_surface_energy() && (!(P.wall_surface_energy() >= 0) || !std::isfinite(P.wall_surface_energy())))
        wp.fail("wall_surface_energy", "must be >= 0 J/m^2, got " + num(P.wall_surface_energy()));
    } else {
      for (const char* f : {"surface_energy", "critical_rolling_angle", "wall_surface_energy", "non_adhesive_walls"}) {
        const auto* fd = P.GetDescriptor()->FindFieldByName(f);
        const bool set = fd->is_repeated() ? P.GetReflection()->FieldSize(P, fd) > 0 : P.GetReflection()->HasField(P, fd);
        if (set) wp.fail(f, "needs an adhesive contact model (contact_model: JKR)");
      }
    }
    const double e = P.has_restitution() ? P.restitution() : 0.5;
    if (!(e > 0 && e <= 1)) wp.fail("restitution", "must be in (0, 1], got " + num(e));
    d.set_restitution(e);
    const double mu_f = P.has_friction() ? P.friction() : 0.5;
    if (!(mu_f >= 0) || !std::isfinite(mu_f)) wp.fail("friction", "must be >= 0, got " + num(mu_f));
    d.set_friction(mu_f);
    // Non-adhesive box faces.
    std::array<std::array<bool, 2>, 3> non_adhesive{};
    for (int i = 0; i < P.non_adhesive_walls_size(); ++i) {
      const std::string& face = P.non_adhesive_walls(i);
      const int axis = face.empty() ? -1 : face[0] - 'x';
      if (axis < 0 || axis > 2 || face.size() > 2 || (face.size() == 2 && face[1] != '-' && face[1] != '+'))
        wp.fail("non_adhesive_walls", "'" + face + "' is not a face: use x-, x+, y-, y+, z-, z+, x, y or z", i);
      if (r.periodic[axis]) wp.fail("non_adhesive_walls", "'" + face + "' is periodic: it has no wall", i);
      if (face.size() == 1 || face[1] == '-') non_adhesive[axis][0] = true;
      if (face.size() == 1 || face[1] == '+') non_adhesive[axis][1] = true;
    }
    for (int a = 0; a < 3; ++a) {
      d.add_domain_lo(r.origin[a]);
      d.add_domain_hi(r.origin[a] + r.size[a]);
      d.add_gravity(r.gravity[a]);
    }
    d.set_periodic_x(r.periodic[0]);
    d.set_periodic_y(r.periodic[1]);
    d.set_periodic_z(r.periodic[2]);
    d.set_fluid_density(r.has_fluid ? r.fluid.rho0 : 0.0);
    d.set_substeps_per_step(r.dem_substeps);
    d.set_substep(r.dt / r.dem_substeps);
    // Walls: every closed face of the box, then the scene's extra walls.
    for (int a = 0; a < 3; ++a) {
      if (r.periodic[a]) continue;
      for (int side = 0; side < 2; ++side) {
        auto* w = d.add_walls();
        for (int k = 0; k < 3; ++k) {
          w->add_point(k == a ? r.origin[a] + side * r.size[a] : r.origin[k]);
          w->add_normal(k == a ? (side == 0 ? 1.0 : -1.0) : 0.0);
        }
        w->set_non_adhesive(non_adhesive[a][side]);
        if (P.has_wall_surface_energy()) w->set_surface_energy(P.wall_surface_energy());
      }
    }
    std::vector<std::pair<std::array<double, 3>, std::array<double, 3>>> planes;
    for (int i = 0; i < P.wall_size(); ++i) {
      require_finite(wp.child("wall", i), "point", P.wall(i).point());
      const auto nrm = arr(P.wall(i).normal());
      const double len = std::hypot(nrm[0], nrm[1], nrm[2]);
      if (!(len > 0) || !std::isfinite(len)) wp.child("wall", i).fail("normal", "must be a non-zero vector");
      auto* w = d.add_walls();
      if (P.has_wall_surface_energy()) w->set_surface_energy(P.wall_surface_energy());
      std::array<double, 3> unit{};
      for (int k = 0; k < 3; ++k) {
        w->add_point(arr(P.wall(i).point())[k]);
        unit[k] = nrm[k] / len;
        w->add_normal(unit[k]);
      }
      planes.push_back({arr(P.wall(i).point()), unit});
    }
    auto* st = d.mutable_particles();
    double min_mass = 1e300, max_radius = 0, min_radius = 1e300;
    std::vector<std::int64_t> ids;
    for (int i = 0; i < np; ++i) {
      const auto& p = P.particle(i);
      const Where w = wp.child("particle", i);
      const std::int64_t id = p.has_id() ? p.id() : i;
      if (id < 0) w.fail("id", "must be >= 0");
      require_positive(w, "radius", p.has_radius(), p.radius(), "m");
      require_positive(w, "density", p.has_density(), p.density(), "kg/m^3");
      if (!p.has_position()) w.fail("position", "missing (required): particle centre [m]");
      require_finite(w, "position", p.position());
      require_finite(w, "velocity", p.velocity());
      require_finite(w, "angular_velocity", p.angular_velocity());
      if (!sc::Particle::Kind_IsValid(p.kind()))
        w.fail("kind", "has no value " + std::to_string(p.kind()) + ": use FREE, FIXED or PRESCRIBED");
      const auto x = arr(p.position());
      for (int a = 0; a < 3; ++a) {
        const double lo = r.origin[a], hi = r.origin[a] + r.size[a];
        if (x[a] < lo || x[a] >= hi)
          w.fail("position", "lies outside the domain along " + std::string(1, "xyz"[a]) + " ([" + num(lo) +
                                 ", " + num(hi) + ") m)");
        if (!r.periodic[a] && (x[a] - p.radius() < lo || x[a] + p.radius() > hi))
          w.fail("position", "the sphere cuts the wall at the " + std::string(1, "xyz"[a]) + " face");
        if (r.periodic[a] && 4 * p.radius() > r.size[a])
          w.fail("radius", "exceeds a quarter of the periodic box along " + std::string(1, "xyz"[a]) +
                               " (a pair must touch through one periodic image only)");
      }
      for (const auto& [pt, nrm] : planes) {
        const double dist = (x[0] - pt[0]) * nrm[0] + (x[1] - pt[1]) * nrm[1] + (x[2] - pt[2]) * nrm[2];
        if (dist < p.radius()) w.fail("position", "the sphere cuts (or lies behind) a particles.wall plane");
      }
      if (r.has_fluid && 2 * p.radius() / r.fluid.dx < 4)
        w.fail("radius", "the particle is " + num(2 * p.radius() / r.fluid.dx) +
                             " cells across; resolved coupling needs at least 4 cells per diameter");
      ids.push_back(id);
      st->add_id(id);
      st->add_radius(p.radius());
      for (double c : x) st->add_position(c);
      for (double c : arr(p.velocity())) st->add_velocity(c);
      for (double c : arr(p.angular_velocity())) st->add_angular_velocity(c);
      d.add_density(p.density());
      d.add_kind(int(p.kind()));
      const double m = p.density() * 4.0 / 3.0 * std::numbers::pi * std::pow(p.radius(), 3);
      min_mass = std::min(min_mass, m);
      if (r.has_fluid)
        r.min_density_ratio = r.min_density_ratio > 0 ? std::min(r.min_density_ratio, p.density() / r.fluid.rho0)
                                                      : p.density() / r.fluid.rho0;
      max_radius = std::max(max_radius, p.radius());
      min_radius = std::min(min_radius, p.radius());
    }
    {
      std::vector<std::int64_t> sorted = ids;
      std::sort(sorted.begin(), sorted.end());
      auto dup = std::adjacent_find(sorted.begin(), sorted.end());
      if (dup != sorted.end()) {
        const int at = int(std::find(ids.begin(), ids.end(), *dup) - ids.begin());
        const int again = int(std::find(ids.begin() + at + 1, ids.end(), *dup) - ids.begin());
        wp.child("particle", again).fail("id", "duplicates the id " + std::to_string(*dup) + " of particle[" +
                                                   std::to_string(at) + "]");
      }
    }
    // Overlap check with a grid of cells of the largest diameter (minimum image on periodic axes).
    {
      const double cell = 2 * max_radius;
      std::array<int, 3> nc{};
      for (int a = 0; a < 3; ++a) nc[a] = int(std::clamp(r.size[a] / cell, 1.0, 1024.0));  // clamped in double
      std::unordered_multimap<long long, int> grid;
      auto key = [&](int i, int j, int k) { return (long long)i + 1024LL * ((long long)j + 1024LL * k); };
      auto pos = [&](int i, int a) { return st->position(3 * i + a); };
      auto cell_of = [&](int i, int a) {
        return int(std::clamp((pos(i, a) - r.origin[a]) / r.size[a] * nc[a], 0.0, nc[a] - 1.0));
      };
      for (int i = 0; i < np; ++i) grid.emplace(key(cell_of(i, 0), cell_of(i, 1), cell_of(i, 2)), i);
      for (int i = 0; i < np; ++i) {
        std::array<int, 3> c{cell_of(i, 0), cell_of(i, 1), cell_of(i, 2)};
        for (int dz = -1; dz <= 1; ++dz)
          for (int dy = -1; dy <= 1; ++dy)
            for (int dxc = -1; dxc <= 1; ++dxc) {
              std::array<int, 3> q{c[0] + dxc, c[1] + dy, c[2] + dz};
              bool skip = false;
              for (int a = 0; a < 3; ++a) {
                if (q[a] < 0 || q[a] >= nc[a]) {
                  if (!r.periodic[a]) skip = true;
                  q[a] = (q[a] + nc[a]) % nc[a];
                }
              }
              if (skip) continue;
              auto range = grid.equal_range(key(q[0], q[1], q[2]));
              for (auto it = range.first; it != range.second; ++it) {
                const int j = it->second;
                if (j <= i) continue;
                double d2 = 0;
                for (int a = 0; a < 3; ++a) {
                  double dd = pos(i, a) - pos(j, a);
                  if (r.periodic[a]) dd -= r.size[a] * std::round(dd / r.size[a]);
                  d2 += dd * dd;
                }
                const double rr = st->radius(i) + st->radius(j);
                if (d2 < rr * rr * (1 - 1e-12))
                  wp.child("particle", j).fail("position", "overlaps particle[" + std::to_string(i) + "] (gap " +
                                                               num(std::sqrt(d2) - rr) + " m)");
              }
            }
      }
    }
    // Stability of the DEM step against the contact time sqrt(m / k_N) (physics.md section 4).
    // Hertz/JKR: k_N = (4/3) E* a at the JKR zero-load radius a0 of the smallest pair, or at
    // a = R*/10 (an overlap of 1 % of R*) without adhesion, whichever is larger.
    double k_n = linear ? P.normal_stiffness() : 0;
    if (!linear) {
      const double e_star = d.youngs_modulus() / (2 * (1 - d.poisson_ratio() * d.poisson_ratio()));
      const double r_star = 0.5 * min_radius;
      const double a0 = std::cbrt(9 * std::numbers::pi * d.surface_energy() * r_star * r_star / e_star);
      k_n = 4.0 / 3.0 * e_star * std::max(a0, 0.1 * r_star);
    }
    r.dem_contact_time = std::sqrt(min_mass / k_n);
    const double sub = r.dt / r.dem_substeps;
    if (sub > r.dem_contact_time / 5)
      wp.fail(linear ? "normal_stiffness" : "youngs_modulus",
              "the DEM step dt/" + std::to_string(r.dem_substeps) + " = " + num(sub) +
                  " s exceeds a fifth of the contact time sqrt(m_min/k_N) = " + num(r.dem_contact_time) +
                  " s; lower the stiffness, or raise time.dem_substeps");
    if (sub > r.dem_contact_time / 20)
      r.warnings.push_back("DEM step is " + num(sub / r.dem_contact_time) +
                           " of the contact time: contacts resolved by fewer than 20 steps are not accurate");
  }

  // ---- output ----
  const Where wo = root.child("output");
  const sc::Output& o = s.output();
  auto interval = [&](const char* field, bool has, std::int64_t v, std::int64_t dflt) {
    if (!has) return dflt;
    if (v < 1) wo.fail(field, "must be >= 1 step, got " + std::to_string(v));
    return v;
  };
  r.field_interval = interval("field_interval", o.has_field_interval(), o.field_interval(), r.steps);
  r.particle_interval = interval("particle_interval", o.has_particle_interval(), o.particle_interval(), r.steps);
  r.report_interval =
      interval("report_interval", o.has_report_interval(), o.report_interval(), std::max<std::int64_t>(1, r.steps / 100));
  r.write_initial = o.has_write_initial() ? o.write_initial() : true;

  // ---- stability ----
  {
    const Where wst = root.child("stability");
    const sc::Stability& st = s.stability();
    if (st.has_check_interval() && st.check_interval() < 1)
      wst.fail("check_interval", "must be >= 1 step, got " + std::to_string(st.check_interval()));
    r.check_interval = st.has_check_interval() ? st.check_interval() : std::min<std::int64_t>(200, r.report_interval);
    auto limit = [&](const char* field, bool has, double v, double dflt, double lo, double hi, bool hi_open) {
      if (!has) return dflt;
      if (!std::isfinite(v) || !(v > lo) || (hi_open ? !(v < hi) : !(v <= hi)))
        wst.fail(field, "must be in (" + num(lo) + ", " + num(hi) + (hi_open ? ")" : "]") + ", got " + num(v));
      return v;
    };
    r.max_lattice_speed = limit("max_lattice_speed", st.has_max_lattice_speed(), st.max_lattice_speed(), 0.4, 0,
                                0.57735026918962576, false);
    r.max_density_deviation = limit("max_density_deviation", st.has_max_density_deviation(),
                                    st.max_density_deviation(), 0.5, 0, 1, true);
    r.max_overlap = limit("max_overlap", st.has_max_overlap(), st.max_overlap(), 0.5, 0, 1, false);
    r.max_particle_speed = limit("max_particle_speed", st.has_max_particle_speed(), st.max_particle_speed(),
                                 r.has_fluid ? 0.5 * r.fluid.dx / r.dt : 0.0, 0, 1e300, false);
  }
  // Set-ups the stability checks would stop at once (exit 4) are refused here, before any server
  // starts (the checks compare with > as these do).
  if (r.has_fluid) {
    // A force along a walled axis is held by the walls: at rest, grad p = F with p = c_s^2 rho in
    // lattice units, so rho spans 3 |F*| (n - 1) across the n cell centres, +-1.5 |F*| (n - 1)
    // about rho0 (the mass, and so the mean, is kept; test Walls.ForceIntoAWallIs...). From the
    // uniform start the sound waves first swing to about twice that (the same test): beyond
    // max_density_deviation the density check would stop the run.
    for (int a = 0; a < 3; ++a) {
      if (r.periodic[a] || r.fluid.body_force[a] == 0) continue;
      const int n = a == 0 ? r.fluid.nx : a == 1 ? r.fluid.ny : r.fluid.nz;
      const double deviation = 1.5 * std::abs(r.fluid.body_force[a]) * (n - 1);
      const std::string what = "along the walled " + std::string(kAxis[a]) +
                               " axis is held by a hydrostatic density gradient of +-" + num(deviation) +
                               " about rho0 at rest (1.5 |G*| (n - 1))";
      if (2 * deviation > r.max_density_deviation)
        root.child("fluid").fail("pressure_gradient", what + "; from the uniform start the sound waves swing to "
                                                          "about twice that, above the stability limit "
                                                          "max_density_deviation = " +
                                                          num(r.max_density_deviation));
      if (deviation > 0.01)
        r.warnings.push_back("the pressure gradient " + what + ": compressibility errors of that order");
    }
    // A starting velocity beyond the speed limits.
    const auto& u = r.fluid.initial_velocity;
    const double u_lat = std::sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
    if (u_lat > r.max_lattice_speed)
      root.child("fluid").fail("initial_velocity", "is " + num(u_lat) + " in lattice units (|u| dt/dx), above "
                                                   "the stability limit max_lattice_speed = " +
                                                   num(r.max_lattice_speed) + "; refine dt or dx");
    if (u_lat > 0.1)
      r.warnings.push_back("initial lattice velocity " + num(u_lat) + " (Mach " + num(u_lat / kCs) +
                           ") is above 0.1: compressibility errors of a few per cent");
  }
  if (r.has_particles && r.max_particle_speed > 0) {
    const sc::Particles& P = s.particles();
    for (int i = 0; i < P.particle_size(); ++i) {
      const auto& p = P.particle(i);
      if (p.kind() == sc::Particle::FIXED) continue;  // held at rest whatever its velocity
      const double v = std::hypot(p.velocity().x(), p.velocity().y(), p.velocity().z());
      if (v > r.max_particle_speed)
        root.child("particles").child("particle", i).fail(
            "velocity", "is " + num(v) + " m/s, above the stability limit max_particle_speed = " +
                            num(r.max_particle_speed) + " m/s" +
                            (s.stability().has_max_particle_speed() ? "" : " (0.5 dx/dt)"));
    }
  }
  if (o.has_duct_error_plane()) {
    if (!r.has_fluid) wo.fail("duct_error_plane", "needs a fluid");
    if (!r.periodic[0] || r.periodic[1] || r.periodic[2])
      wo.fail("duct_error_plane", "the duct comparison needs periodic x and walls in y and z");
    if (r.fluid.pressure_gradient[1] != 0 || r.fluid.pressure_gradient[2] != 0 || r.fluid.pressure_gradient[0] == 0)
      wo.fail("duct_error_plane", "the duct comparison needs a pressure gradient along x only");
    if (!r.fluid.solid.empty()) wo.fail("duct_error_plane", "the duct comparison needs a duct without obstacles");
    if (o.duct_error_plane() < 0 || o.duct_error_plane() >= r.fluid.nx)
      wo.fail("duct_error_plane", "must be an x index in [0, " + std::to_string(r.fluid.nx) + ")");
    r.duct_error_plane = o.duct_error_plane();
  }
  if (!r.has_fluid && !r.has_particles)
    root.fail_here("the scene has neither a fluid nor particles: nothing to simulate");
  return r;
}

ResolvedScene load_scene_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(path + ": cannot open the scene file");
  std::ostringstream ss;
  ss << in.rdbuf();
  return parse_scene(ss.str(), path);
}

double fluid_memory_estimate(const FluidLattice& f) {
  return double(f.cells()) *
         fluid::lattice_bytes_per_cell(f.precision == "float" ? fluid::Precision::kFloat : fluid::Precision::kDouble);
}

void print_check(const ResolvedScene& r, std::ostream& out) {
  out << "scene: " << r.name << " (" << r.file << ")\n";
  out << "domain: origin (" << r.origin[0] << ", " << r.origin[1] << ", " << r.origin[2] << ") m, size ("
      << r.size[0] << ", " << r.size[1] << ", " << r.size[2] << ") m, periodic " << (r.periodic[0] ? "x" : "")
      << (r.periodic[1] ? "y" : "") << (r.periodic[2] ? "z" : "")
      << (r.periodic[0] || r.periodic[1] || r.periodic[2] ? "" : "none") << "\n";
  out << "coupling step dt = " << r.dt << " s, steps = " << r.steps << ", simulated time = " << r.steps * r.dt
      << " s\n";
  if (r.has_fluid) {
    const auto& f = r.fluid;
    out << "fluid: lattice " << f.nx << " x " << f.ny << " x " << f.nz << " = " << f.cells() << " cells, dx = " << f.dx
        << " m, precision " << f.precision << "\n";
    out << "  tau = " << f.tau << ", lattice viscosity = " << f.nu_lattice << ", dt = " << f.dt << " s\n";
    out << "  body force (lattice) = (" << f.body_force[0] << ", " << f.body_force[1] << ", " << f.body_force[2]
        << ")\n";
    const double u_lat = f.expected_max_velocity * f.dt / f.dx;
    out << "  expected peak velocity = " << f.expected_max_velocity << " m/s (" << f.flow_estimate
        << "), lattice " << u_lat << ", Mach " << u_lat / kCs << "\n";
    // Reynolds number on the smallest closed width.
    double width = 0;
    for (int a = 0; a < 3; ++a)
      if (!r.periodic[a]) width = width == 0 ? r.size[a] : std::min(width, r.size[a]);
    if (width > 0) out << "  channel Reynolds number (peak velocity x smallest width / nu) = "
                       << f.expected_max_velocity * width / f.nu << "\n";
    out << "  memory estimate (one population set) = " << fluid_memory_estimate(f) / 1e6 << " MB\n";
  } else {
    out << "fluid: none (no fluid server is started)\n";
  }
  if (r.has_particles) {
    const int n = r.dem.particles().id_size();
    double dmin = 1e300, dmax = 0;
    for (double rad : r.dem.particles().radius()) dmin = std::min(dmin, 2 * rad), dmax = std::max(dmax, 2 * rad);
    out << "particles: " << n << ", diameter " << dmin << " .. " << dmax << " m";
    if (r.has_fluid) out << " (" << dmin / r.fluid.dx << " .. " << dmax / r.fluid.dx << " cells)";
    out << ", contact model " << r.dem.contact_model() << "\n";
    const double sub = r.dt / r.dem_substeps;
    out << "  DEM step = dt/" << r.dem_substeps << " = " << sub << " s; contact time sqrt(m_min/k_N) = "
        << r.dem_contact_time << " s; ratio " << sub / r.dem_contact_time << " (limit 0.2)\n";
    if (r.has_fluid) {
      const double up = r.fluid.expected_max_velocity;
      out << "  particle Reynolds number (peak fluid velocity x d / nu) = " << up * dmax / r.fluid.nu << "\n";
    }
  } else {
    out << "particles: none (no DEM server is started)\n";
  }
  out << "output: fields every " << r.field_interval << " steps, particles every " << r.particle_interval
      << ", report every " << r.report_interval << "\n";
  out << "stability checks: every " << r.check_interval << " steps; limits: lattice speed " << r.max_lattice_speed
      << ", density deviation " << r.max_density_deviation << ", overlap " << r.max_overlap << " radii";
  if (r.max_particle_speed > 0) out << ", particle speed " << r.max_particle_speed << " m/s";
  out << "\n";
  if (r.warnings.empty()) out << "warnings: none\n";
  for (const auto& w : r.warnings) out << "warning: " << w << "\n";
}

}  // namespace coord
