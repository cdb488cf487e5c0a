// Agglomerates: connected components of the particle contact graph (issue: adhesive DEM). Each
// has its member count, its centre (the mean of the members' centres, unwrapped across periodic
// boundaries along the contact paths) and its members' ids.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <vector>

namespace coord {

struct Agglomerate {
  std::vector<std::int64_t> ids;
  std::array<double, 3> centre{};
  std::vector<std::array<double, 3>> positions;  // of ids, unwrapped along the contacts
};

// ids/radius [N], position [N][3] (SI); pairs: contacting id pairs [M][2]; box lo/size and
// periodic axes for the unwrapping. Singles (particles without contacts) are agglomerates of one.
// Sorted by size, largest first.
std::vector<Agglomerate> find_agglomerates(const std::vector<std::int64_t>& ids, const std::vector<double>& position,
                                           const std::vector<std::int64_t>& pairs,
                                           const std::array<double, 3>& box_size, const std::array<bool, 3>& periodic);

// The line distances are measured from (a duct's centreline): through `point` along `axis`.
struct Centreline {
  std::array<double, 3> point{};
  int axis = 0;
};

// What the paper reads of an agglomerate (its Fig. S7): the centre of the members' circumscribed
// box (spheres included), back in the box on periodic axes, and its distance from the centreline;
// the members farthest (P_f) and nearest (P_n) the centreline and their distances; the members in
// contact with a wall. Distances perpendicular to the centreline, by the minimum image on
// periodic axes.
struct AgglomerateReading {
  std::array<double, 3> box_centre{};
  double box_distance = 0;
  std::int64_t far_id = -1, near_id = -1;
  double far_distance = 0, near_distance = 0;
  std::int64_t wall_members = 0;
};
// radius_of(id) and touches_wall(id) look up a member.
AgglomerateReading read_agglomerate(const Agglomerate& g, const std::function<double(std::int64_t)>& radius_of,
                                    const std::function<bool(std::int64_t)>& touches_wall, const Centreline& line,
                                    const std::array<double, 3>& origin, const std::array<double, 3>& box_size,
                                    const std::array<bool, 3>& periodic);

double distance_from_centreline(const std::array<double, 3>& x, const Centreline& line,
                                const std::array<double, 3>& box_size, const std::array<bool, 3>& periodic);

}  // namespace coord
