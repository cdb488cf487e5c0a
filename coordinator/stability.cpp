// The stability stress map: the embedded map and the warnings (stability.hpp).
#include "stability.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <numbers>
#include <set>
#include <sstream>

namespace coord {
namespace stability {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kPi = std::numbers::pi;

std::string g4(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.4g", v);
  return b;
}

}  // namespace

double abraham_cd(double re) { return 0.292386 * std::pow(1 + 9.06 / std::sqrt(re), 2); }

double abraham_terminal_speed(double d, double density_ratio, double nu, double g) {
  // C_D u^2 = C0 (sqrt(u) sqrt(u) + delta0 sqrt(nu / d) sqrt(u))^2 = K = (4/3) |r - 1| g d:
  // a quadratic in s = sqrt(u): s^2 + b s - sqrt(K / C0) = 0.
  const double K = 4.0 / 3.0 * std::abs(density_ratio - 1) * g * d;
  if (!(K > 0)) return 0;
  const double b = 9.06 * std::sqrt(nu / d), c = std::sqrt(K / 0.292386);
  const double s = 0.5 * (-b + std::sqrt(b * b + 4 * c));
  return s * s;
}

// ---- CSV ------------------------------------------------------------------------------------------

std::string csv_header() {
  return "case,tau,u_lattice,density_ratio,re_p,surface_energy,solid_fraction,status,exit_code,error,caught,message";
}

namespace {
std::string num_or_empty(double v) {
  if (std::isnan(v)) return "";
  char b[40];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}
std::string quote(const std::string& s) {
  std::string q = "\"";
  for (char c : s) {
    if (c == '"') q += '"';
    q += c == '\n' ? ' ' : c;
  }
  return q + '"';
}
std::vector<std::string> split_csv(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  bool in_quotes = false;
  for (std::size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (in_quotes) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        cur += '"';
        ++i;
      } else if (c == '"') {
        in_quotes = false;
      } else {
        cur += c;
      }
    } else if (c == '"') {
      in_quotes = true;
    } else if (c == ',') {
      out.push_back(cur);
      cur.clear();
    } else if (c != '\r') {
      cur += c;
    }
  }
  out.push_back(cur);
  return out;
}
double to_num(const std::string& s) {
  if (s.empty()) return kNaN;
  try {
    return std::stod(s);
  } catch (...) {
    return kNaN;
  }
}
}  // namespace

std::string csv_line(const MapRow& r) {
  return r.kind + ',' + num_or_empty(r.tau) + ',' + num_or_empty(r.u_lattice) + ',' + num_or_empty(r.density_ratio) +
         ',' + num_or_empty(r.re_p) + ',' + num_or_empty(r.surface_energy) + ',' + num_or_empty(r.solid_fraction) +
         ',' + r.status + ',' + std::to_string(r.exit_code) + ',' + num_or_empty(r.error) + ',' + r.caught + ',' +
         quote(r.message);
}

std::vector<MapRow> parse_map_csv(const std::string& text) {
  std::vector<MapRow> rows;
  std::istringstream in(text);
  std::string line;
  bool header = true;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (header) {
      header = false;
      if (line.rfind("case,", 0) == 0) continue;
    }
    const auto f = split_csv(line);
    if (f.size() < 12) continue;
    MapRow r;
    r.kind = f[0];
    r.tau = to_num(f[1]);
    r.u_lattice = to_num(f[2]);
    r.density_ratio = to_num(f[3]);
    r.re_p = to_num(f[4]);
    r.surface_energy = to_num(f[5]);
    r.solid_fraction = to_num(f[6]);
    r.status = f[7];
    r.exit_code = int(to_num(f[8]));
    r.error = to_num(f[9]);
    r.caught = f[10];
    r.message = f[11];
    rows.push_back(r);
  }
  return rows;
}

// ---- the scene on the map's axes -------------------------------------------------------------------

SetUp describe(const ResolvedScene& s) {
  SetUp u;
  u.fluid = s.has_fluid;
  if (s.has_fluid) {
    u.tau = s.fluid.tau;
    u.u_lattice = s.fluid.expected_max_velocity * s.fluid.dt / s.fluid.dx;
    u.u_estimate = s.fluid.flow_estimate;
  }
  if (!s.has_particles) return u;
  const auto& P = s.scene.particles();
  u.particles = P.particle_size();
  double volume = 0;
  for (const auto& p : P.particle()) volume += 4.0 / 3.0 * kPi * p.radius() * p.radius() * p.radius();
  double box = s.size[0] * s.size[1] * s.size[2];
  if (s.has_fluid && !s.fluid.solid.empty()) {
    const auto solid = std::count_if(s.fluid.solid.begin(), s.fluid.solid.end(), [](auto v) { return v != 0; });
    box *= 1.0 - double(solid) / double(s.fluid.solid.size());
  }
  u.solid_fraction = box > 0 ? volume / box : 0;
  u.surface_energy = P.contact_model() == lbmdem::scene::Particles::JKR ? P.surface_energy() : 0.0;
  if (s.has_fluid && u.particles == 1) {
    const auto& p = P.particle(0);
    u.density_ratio = p.density() / s.fluid.rho0;
    const double g = std::hypot(s.gravity[0], s.gravity[1], s.gravity[2]);
    const double d = 2 * p.radius();
    const double ut = abraham_terminal_speed(d, u.density_ratio, s.fluid.nu, g);
    u.re_p = ut > 0 ? ut * d / s.fluid.nu : s.fluid.expected_max_velocity * d / s.fluid.nu;
  }
  return u;
}

// ---- warnings ---------------------------------------------------------------------------------------

namespace {

struct Axis {
  const char* label;
  double MapRow::*field;
  double value;
};

bool same(double a, double b) { return std::abs(a - b) <= 1e-9 * std::max(std::abs(a), std::abs(b)); }

struct Region {
  bool covered = true;
  std::string not_covered;          // which axis is outside and the map's range
  std::string where;                // "tau 0.65 between 0.6 and 0.8, ..."
  std::vector<const MapRow*> near;  // the grid corners around the set-up
};

// The map points of `kind` around the set-up: on each axis the nearest map value at or below
// and at or above the scene's value (a grid cell of the sweep; the point itself when it is one).
Region locate(const std::vector<MapRow>& map, const std::string& kind, const std::vector<Axis>& axes) {
  Region reg;
  std::vector<const MapRow*> rows;
  for (const auto& r : map)
    if (r.kind == kind) rows.push_back(&r);
  if (rows.empty()) {
    reg.covered = false;
    reg.not_covered = "the map has no " + kind + " points";
    return reg;
  }
  std::vector<std::pair<double, double>> bracket;
  for (const auto& a : axes) {
    std::set<double> values;
    for (const auto* r : rows)
      if (!std::isnan(r->*a.field)) values.insert(r->*a.field);
    if (values.empty()) continue;
    const double lo_map = *values.begin(), hi_map = *values.rbegin();
    const bool inside = a.value >= lo_map * (1 - 1e-9) && a.value <= hi_map * (1 + 1e-9);
    if (!inside) {
      reg.covered = false;
      if (!reg.not_covered.empty()) reg.not_covered += ", ";
      reg.not_covered +=
          std::string(a.label) + " " + g4(a.value) + " outside the map's " + g4(lo_map) + " .. " + g4(hi_map);
      bracket.push_back({kNaN, kNaN});
      continue;
    }
    double lo = lo_map, hi = hi_map;
    for (double v : values) {
      if (v <= a.value * (1 + 1e-9)) lo = v;
      if (v >= a.value * (1 - 1e-9)) {
        hi = v;
        break;
      }
    }
    bracket.push_back({lo, hi});
    if (!reg.where.empty()) reg.where += ", ";
    reg.where += std::string(a.label) + " " + g4(a.value) +
                 (same(lo, hi) ? " (a map value)" : " between " + g4(lo) + " and " + g4(hi));
  }
  if (!reg.covered) return reg;
  for (const auto* r : rows) {
    bool in = true;
    for (std::size_t i = 0; i < axes.size() && in; ++i) {
      const double v = r->*axes[i].field;
      if (std::isnan(v) || std::isnan(bracket[i].first)) continue;
      in = same(v, bracket[i].first) || same(v, bracket[i].second);
    }
    if (in) reg.near.push_back(r);
  }
  return reg;
}

std::string point_name(const MapRow& r) {
  std::ostringstream o;
  if (r.kind == "duct") {
    o << "duct flow at tau " << g4(r.tau) << ", peak lattice velocity " << g4(r.u_lattice);
  } else if (r.kind == "sphere") {
    o << "settling sphere at tau " << g4(r.tau) << ", density ratio " << g4(r.density_ratio) << ", Re_p " << g4(r.re_p);
  } else {
    o << "adhesive suspension at surface energy " << g4(r.surface_energy * 1e3) << " mJ/m^2, solid fraction "
      << g4(r.solid_fraction * 100) << " %";
  }
  return o.str();
}

std::string outcome(const MapRow& r) {
  std::string m = r.message.size() > 220 ? r.message.substr(0, 217) + "..." : r.message;
  if (r.status == "missed")
    return "finished (exit " + std::to_string(r.exit_code) +
           ") with output the instability detector did not flag: " + m;
  return "went unstable (exit " + std::to_string(r.exit_code) + ", " +
         (r.caught == "caught" ? std::string("caught") : std::string("not caught")) + "): " + m;
}

}  // namespace

std::vector<MapLine> map_lines_against(const ResolvedScene& scene, const std::vector<MapRow>& map) {
  std::vector<MapLine> out;
  auto note = [&](std::string text) { out.push_back({MapLine::Kind::kNote, std::move(text)}); };
  auto warn = [&](std::string text) { out.push_back({MapLine::Kind::kWarning, std::move(text)}); };
  if (map.empty()) {
    note(
        "stability map: no measured map was compiled in (data/stability_map.csv was missing at build "
        "time); the set-up is not compared");
    return out;
  }
  const SetUp u = describe(scene);
  struct Compared {
    std::string kind, label;
    std::vector<Axis> axes;
  };
  std::vector<Compared> cases;
  if (u.fluid && u.particles == 1) {
    cases.push_back({"sphere",
                     "settling sphere",
                     {{"tau", &MapRow::tau, u.tau},
                      {"density ratio", &MapRow::density_ratio, u.density_ratio},
                      {"Re_p", &MapRow::re_p, u.re_p}}});
  }
  if (u.fluid && u.u_lattice > 0)
    cases.push_back({"duct",
                     "duct flow",
                     {{"tau", &MapRow::tau, u.tau}, {"peak lattice velocity", &MapRow::u_lattice, u.u_lattice}}});
  if (u.particles > 1)
    cases.push_back({"suspension",
                     "adhesive suspension",
                     {{"surface energy [J/m^2]", &MapRow::surface_energy, u.surface_energy},
                      {"solid fraction", &MapRow::solid_fraction, u.solid_fraction}}});
  if (cases.empty()) {
    std::string why = !u.fluid ? "a DEM-only scene" : "a fluid with no driving force and no single sphere";
    note("stability map: the map does not cover this set-up (" + why +
         "; the map holds duct flow, a settling sphere and an adhesive suspension)");
    return out;
  }
  std::vector<std::string> stable, uncovered;
  for (const auto& c : cases) {
    const Region reg = locate(map, c.kind, c.axes);
    if (!reg.covered) {
      uncovered.push_back(c.label + ": " + reg.not_covered);
      continue;
    }
    int n_stable = 0, n_unstable = 0;
    double worst_error = kNaN;
    for (const auto* r : reg.near) {
      if (r->unstable()) {
        ++n_unstable;
        warn("stability map: the " + point_name(*r) + " " + outcome(*r) + " [this scene, " + c.label + ": " +
             reg.where + "]");
      } else if ((r->status == "stable" || r->status == "not_steady") &&
                 std::abs(r->error) > (r->kind == "sphere" ? 0.5 : 0.1)) {
        // Finite and not flagged, but far from the reference: worth a warning of its own. The
        // duct's reference is exact (a correct run is within 1-6 % from the wall slip); the
        // sphere's is the unbounded Abraham speed, which the 6-diameter box undercuts by 10-35 %.
        ++n_unstable;
        warn("stability map: the " + point_name(*r) + " stayed finite but its error against the reference is " +
             g4(r->error * 100) + " %" +
             (r->status == "not_steady" ? " (run capped before the steady state: " + r->message + ")" : "") +
             " [this scene, " + c.label + ": " + reg.where + "]");
      } else if (r->status == "stable" || r->status == "not_steady") {
        ++n_stable;
        if (!std::isnan(r->error) && !(std::abs(r->error) <= std::abs(worst_error))) worst_error = r->error;
      }
    }
    if (n_unstable == 0)
      stable.push_back(c.label + " (" + reg.where + "): " + std::to_string(n_stable) + " neighbouring map point" +
                       (n_stable == 1 ? "" : "s") + " stable" +
                       (std::isnan(worst_error) ? "" : ", error up to " + g4(std::abs(worst_error) * 100) + " %"));
  }
  auto join = [](const std::vector<std::string>& v) {
    std::string s;
    for (const auto& x : v) s += (s.empty() ? "" : "; ") + x;
    return s;
  };
  if (!stable.empty()) note("stability map: inside the measured stable region: " + join(stable));
  if (!uncovered.empty()) note("stability map: the map does not cover this set-up: " + join(uncovered));
  return out;
}

}  // namespace stability

std::vector<MapLine> stability_map_lines(const ResolvedScene& scene) {
  static const std::vector<stability::MapRow> map = stability::parse_map_csv(stability::embedded_map_csv());
  return stability::map_lines_against(scene, map);
}

}  // namespace coord
