#include "geometry/channel.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <sstream>
#include <stdexcept>

namespace geom {

namespace {

using Vec2 = Eigen::Vector2d;

std::string number(double v) {
  std::ostringstream out;
  out.precision(6);
  out << v;
  return out.str();
}

void require_positive(const char* member, double v) {
  if (!(v > 0) || !std::isfinite(v))
    throw std::invalid_argument(std::string("ChannelSpec.") + member + " must be positive and finite, got " +
                                number(v));
}

void validate(const ChannelSpec& s) {
  require_positive("aperture", s.aperture);
  require_positive("period", s.period);
  require_positive("width", s.width);
  if (!s.origin.allFinite()) throw std::invalid_argument("ChannelSpec.origin must be finite");
  const double alpha = s.open_angle_deg;
  if (!(alpha > 0) || !(alpha <= 180))
    throw std::invalid_argument(
        "ChannelSpec.open_angle_deg must be in (0, 180] degrees (at 0 the legs of the V "
        "are vertical and endless), got " +
        number(alpha));
  const double limit = min_open_angle_deg(s.aperture, s.period);
  if (!(alpha > limit))
    throw std::invalid_argument("ChannelSpec.open_angle_deg " + number(alpha) +
                                " folds the inner (upper) wall of the V over itself: with aperture " +
                                number(s.aperture) + " and period " + number(s.period) +
                                " the open angle must exceed 180 - 4 atan(period / (2 aperture)) = " + number(limit) +
                                " degrees");
}

Vec2 left_normal(const Vec2& t) { return {-t.y(), t.x()}; }

// The point of the offset line at distance `offset` (to the left) where the offset lines of the
// segments with unit directions t_in and t_out meet: vertex + offset m, m = (n_in + n_out) /
// (1 + n_in . n_out), which has m . n_in = m . n_out = 1.
Vec2 mitre(const Vec2& vertex, const Vec2& t_in, const Vec2& t_out, double offset) {
  const Vec2 n_in = left_normal(t_in), n_out = left_normal(t_out);
  return vertex + offset * (n_in + n_out) / (1.0 + n_in.dot(n_out));
}

}  // namespace

double min_open_angle_deg(double aperture, double period) {
  const double limit = 180.0 - 4.0 * std::atan(period / (2.0 * aperture)) * 180.0 / std::numbers::pi;
  return std::max(0.0, limit);
}

Surface extruded_polyline(std::string name, const std::vector<Vec2>& xz, double y0, double y1, bool fluid_on_left) {
  Surface s;
  s.name = std::move(name);
  for (const Vec2& p : xz) {
    s.vertices.emplace_back(p.x(), y0, p.y());
    s.vertices.emplace_back(p.x(), y1, p.y());
  }
  for (std::uint32_t k = 0; k + 1 < xz.size(); ++k) {
    // Corners a0 = (start, y0), a1 = (start, y1), b0 = (end, y0), b1 = (end, y1). (a0, b0, b1)
    // has the normal (b0 - a0) x (b1 - a0) = (y1 - y0) (-t_z, 0, t_x) |segment|: to the left.
    const std::uint32_t a0 = 2 * k, a1 = a0 + 1, b0 = a0 + 2, b1 = a0 + 3;
    if (fluid_on_left) {
      s.triangles.push_back({a0, b0, b1});
      s.triangles.push_back({a0, b1, a1});
    } else {
      s.triangles.push_back({a0, b1, b0});
      s.triangles.push_back({a0, a1, b1});
    }
  }
  return s;
}

Channel make_channel(const ChannelSpec& spec) {
  validate(spec);
  const double P = spec.period, h = 0.5 * spec.aperture;
  const double theta = (90.0 - 0.5 * spec.open_angle_deg) * std::numbers::pi / 180.0;
  const double depth = 0.25 * P * std::tan(theta);
  const double x0 = spec.origin.x();
  const double zc = spec.origin.z() + spec.aperture + depth + h / std::cos(theta);

  const std::array<Vec2, 5> centre = {Vec2{x0, zc}, Vec2{x0 + 0.25 * P, zc}, Vec2{x0 + 0.5 * P, zc - depth},
                                      Vec2{x0 + 0.75 * P, zc}, Vec2{x0 + P, zc}};
  // Unit directions of the four segments: straight, descending leg, ascending leg, straight.
  const std::array<Vec2, 4> dir = {Vec2{1, 0}, Vec2{std::cos(theta), -std::sin(theta)},
                                   Vec2{std::cos(theta), std::sin(theta)}, Vec2{1, 0}};
  std::array<std::vector<Vec2>, 2> line;  // lower (offset -h), upper (+h)
  for (int w = 0; w < 2; ++w) {
    const double offset = w == 0 ? -h : h;
    line[w].push_back(centre[0] + Vec2{0, offset});  // the end segments are along x: normal +z
    for (int j = 1; j < 4; ++j) line[w].push_back(mitre(centre[j], dir[j - 1], dir[j], offset));
    line[w].push_back(centre[4] + Vec2{0, offset});
  }

  Channel c;
  const double y0 = spec.origin.y(), y1 = spec.origin.y() + spec.width;
  c.walls[0] = extruded_polyline("lower", line[0], y0, y1, true);
  c.walls[1] = extruded_polyline("upper", line[1], y0, y1, false);
  for (const Surface& wall : c.walls)
    if (const auto problem = surface_problem(wall))
      throw std::invalid_argument(
          "ChannelSpec.open_angle_deg " + number(spec.open_angle_deg) + " is too close to the fold limit " +
          number(min_open_angle_deg(spec.aperture, spec.period)) + " degrees: wall " + wall.name + ", " + *problem);
  c.box_size = {P, spec.width, depth + h / std::cos(theta) + h + 2.0 * spec.aperture};
  for (int j = 0; j < 5; ++j) c.centreline[j] = {centre[j].x(), y0 + 0.5 * spec.width, centre[j].y()};
  return c;
}

}  // namespace geom
