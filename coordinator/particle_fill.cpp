#include "particle_fill.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <stdexcept>
#include <unordered_map>

namespace coord {

double FillRandom::normal() {
  const double u1 = 1.0 - uniform();  // (0, 1]: the logarithm stays finite
  const double u2 = uniform();
  return std::sqrt(-2.0 * std::log(u1)) * std::cos(2.0 * std::numbers::pi * u2);
}

double FillRandom::radius(const RadiusRule& rule) {
  switch (rule.kind) {
    case RadiusRule::kFixed:
      return rule.radius;
    case RadiusRule::kUniform:
      return rule.min + (rule.max - rule.min) * uniform();
    case RadiusRule::kLogNormal:
      // Within [min, max] around the median at least one draw in a few thousand lands for any
      // sigma the range leaves room for; a range that misses the distribution's mass is refused.
      for (int k = 0; k < 1000000; ++k) {
        const double r = rule.radius * std::exp(rule.sigma * normal());
        if (r >= rule.min && r <= rule.max) return r;
      }
      throw std::runtime_error("no radius drawn in [min, max] in 1e6 draws: widen the range or lower sigma");
  }
  return rule.radius;
}

std::vector<double> draw_radii(FillRandom& random, const RadiusRule& rule, std::int64_t count, double volume) {
  std::vector<double> radii;
  const auto ball = [](double r) { return (4.0 / 3.0) * std::numbers::pi * r * r * r; };
  if (count >= 0) {
    radii.reserve(std::size_t(count));
    for (std::int64_t i = 0; i < count; ++i) radii.push_back(random.radius(rule));
  } else if (rule.kind == RadiusRule::kFixed) {
    radii.assign(std::size_t(std::llround(volume / ball(rule.radius))), rule.radius);
  } else {
    double total = 0;
    while (total < volume) {
      const double r = random.radius(rule);
      // Keep the one that crosses the target only if the total ends nearer to it with it.
      if (total + ball(r) - volume > volume - total) break;
      radii.push_back(r);
      total += ball(r);
    }
  }
  std::stable_sort(radii.begin(), radii.end(), [](double a, double b) { return a > b; });
  return radii;
}

namespace {

// Hashed grid of the spheres, cells at least as wide as the largest diameter plus the gap, so
// that a sphere meets only the spheres of the 3 x 3 x 3 cells around its own.
class SphereGrid {
 public:
  SphereGrid(const FillSpace& s, double largest_radius) : s_(s) {
    const double cell = 2 * largest_radius + s.gap;
    for (int a = 0; a < 3; ++a) n_[a] = std::int64_t(std::clamp(std::floor(s.size[a] / cell), 1.0, double(1 << 20)));
  }
  void add(const Sphere& sp) {
    spheres_.push_back(sp);
    const auto c = cell_of(sp.x);
    cells_[key(c[0], c[1], c[2])].push_back(int(spheres_.size() - 1));
  }
  // No sphere within r + its radius + gap of x.
  bool clear(const std::array<double, 3>& x, double r) const {
    const auto c = cell_of(x);
    std::array<std::vector<std::int64_t>, 3> near;
    for (int a = 0; a < 3; ++a) {
      if (s_.periodic[a] && n_[a] < 3) {
        for (std::int64_t k = 0; k < n_[a]; ++k) near[a].push_back(k);
        continue;
      }
      for (std::int64_t k = c[a] - 1; k <= c[a] + 1; ++k) {
        if (s_.periodic[a])
          near[a].push_back((k + n_[a]) % n_[a]);
        else if (k >= 0 && k < n_[a])
          near[a].push_back(k);
      }
    }
    for (std::int64_t z : near[2])
      for (std::int64_t y : near[1])
        for (std::int64_t xx : near[0]) {
          const auto it = cells_.find(key(xx, y, z));
          if (it == cells_.end()) continue;
          for (int j : it->second) {
            const Sphere& o = spheres_[std::size_t(j)];
            double d2 = 0;
            for (int a = 0; a < 3; ++a) {
              double d = x[a] - o.x[a];
              if (s_.periodic[a]) d -= s_.size[a] * std::round(d / s_.size[a]);
              d2 += d * d;
            }
            const double reach = r + o.r + s_.gap;
            if (d2 < reach * reach) return false;
          }
        }
    return true;
  }

 private:
  std::array<std::int64_t, 3> cell_of(const std::array<double, 3>& x) const {
    std::array<std::int64_t, 3> c{};
    for (int a = 0; a < 3; ++a) {
      double f = (x[a] - s_.origin[a]) / s_.size[a];
      if (s_.periodic[a]) f -= std::floor(f);
      c[a] = std::clamp(std::int64_t(std::floor(f * double(n_[a]))), std::int64_t(0), n_[a] - 1);
    }
    return c;
  }
  std::uint64_t key(std::int64_t x, std::int64_t y, std::int64_t z) const {
    return std::uint64_t(x + n_[0] * (y + n_[1] * z));
  }

  const FillSpace& s_;
  std::array<std::int64_t, 3> n_{1, 1, 1};
  std::vector<Sphere> spheres_;
  std::unordered_map<std::uint64_t, std::vector<int>> cells_;
};

}  // namespace

FillResult place_spheres(FillRandom& random, const FillSpace& space, const std::vector<double>& radii,
                         const std::vector<Sphere>& existing, std::int64_t max_draws) {
  double largest = 0;
  for (double r : radii) largest = std::max(largest, r);
  for (const Sphere& e : existing) largest = std::max(largest, e.r);
  SphereGrid grid(space, largest);
  for (const Sphere& e : existing) grid.add(e);
  FillResult out;
  out.placed.reserve(radii.size());
  for (double r : radii) {
    bool placed = false;
    for (std::int64_t k = 0; k < max_draws && !placed; ++k) {
      Sphere sp{{}, r};
      for (int a = 0; a < 3; ++a) sp.x[a] = space.lo[a] + (space.hi[a] - space.lo[a]) * random.uniform();
      ++out.draws;
      if (!space.clear(sp.x, r + space.gap) || !grid.clear(sp.x, r)) continue;
      grid.add(sp);
      out.placed.push_back(sp);
      placed = true;
    }
    if (!placed) break;
  }
  return out;
}

}  // namespace coord
