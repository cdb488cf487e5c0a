// Agglomerates: connected components of the particle contact graph (issue: adhesive DEM). Each
// has its member count, its centre (the mean of the members' centres, unwrapped across periodic
// boundaries along the contact paths) and its members' ids.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

namespace coord {

struct Agglomerate {
  std::vector<std::int64_t> ids;
  std::array<double, 3> centre{};
};

// ids/radius [N], position [N][3] (SI); pairs: contacting id pairs [M][2]; box lo/size and
// periodic axes for the unwrapping. Singles (particles without contacts) are agglomerates of one.
// Sorted by size, largest first.
std::vector<Agglomerate> find_agglomerates(const std::vector<std::int64_t>& ids, const std::vector<double>& position,
                                           const std::vector<std::int64_t>& pairs,
                                           const std::array<double, 3>& box_size, const std::array<bool, 3>& periodic);

}  // namespace coord
