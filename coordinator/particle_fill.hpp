// Random sequential placement of particles (scene: particles.fill): radii drawn from a size rule,
// centres drawn uniformly in a region until a sphere clears what is already there. No scene or
// protobuf types: the scene reader (scene_fill.cpp) says what is solid through `Space::clear`.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <random>
#include <string>
#include <vector>

namespace coord {

// How radii are drawn. kFixed: `radius`; kUniform: uniform in [min, max]; kLogNormal: ln r normal
// with median `radius` and standard deviation `sigma`, drawn again outside [min, max].
struct RadiusRule {
  enum Kind { kFixed, kUniform, kLogNormal } kind = kFixed;
  double radius = 0, min = 0, max = 0, sigma = 0;
  double largest() const { return kind == kFixed ? radius : max; }
};

// The draws of one fill: std::mt19937_64 (fixed bit for bit by the standard) and our own
// conversions to real numbers, so that the same seed gives the same particles with any library.
class FillRandom {
 public:
  explicit FillRandom(std::uint64_t seed) : engine_(seed) {}
  double uniform() { return double(engine_() >> 11) * 0x1.0p-53; }  // [0, 1)
  double normal();                                                   // Box-Muller, one of the pair
  double radius(const RadiusRule& rule);                             // throws std::runtime_error

 private:
  std::mt19937_64 engine_;
};

// Radii for `count` particles, or (count < 0) for a total volume of `volume` [m^3]: drawn until
// the volume is reached, the last one kept only if that brings the total closer. Largest first.
std::vector<double> draw_radii(FillRandom& random, const RadiusRule& rule, std::int64_t count, double volume);

struct Sphere {
  std::array<double, 3> x{};
  double r = 0;
};

// Where the particles go: the box (minimum image on the periodic axes), the region of the
// centres, the spheres already placed, and the test of walls and solids: clear(x, r) is true when
// a sphere of radius r at x (r already grown by the gap) touches no wall, obstacle, surface or
// solid cell.
struct FillSpace {
  std::array<double, 3> origin{}, size{};
  std::array<bool, 3> periodic{};
  std::array<double, 3> lo{}, hi{};  // region of the centres, inside the box
  double gap = 0;
  std::function<bool(const std::array<double, 3>&, double)> clear;
};

struct FillResult {
  std::vector<Sphere> placed;  // in the order placed (the radii's order)
  std::int64_t draws = 0;      // centre draws in all
};

// Places spheres of `radii` in order, each after at most `max_draws` centre draws; stops at the
// first that finds no place (result.placed.size() < radii.size()). `existing` are obstacles.
inline constexpr std::int64_t kFillDrawsPerParticle = 100000;
FillResult place_spheres(FillRandom& random, const FillSpace& space, const std::vector<double>& radii,
                         const std::vector<Sphere>& existing, std::int64_t max_draws = kFillDrawsPerParticle);

}  // namespace coord
