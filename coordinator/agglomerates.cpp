#include "agglomerates.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <unordered_map>

namespace coord {

std::vector<Agglomerate> find_agglomerates(const std::vector<std::int64_t>& ids, const std::vector<double>& position,
                                           const std::vector<std::int64_t>& pairs,
                                           const std::array<double, 3>& box_size, const std::array<bool, 3>& periodic) {
  const std::size_t n = ids.size();
  if (position.size() != 3 * n) throw std::invalid_argument("find_agglomerates: position must be [N][3]");
  if (pairs.size() % 2) throw std::invalid_argument("find_agglomerates: pairs must be [M][2]");
  std::unordered_map<std::int64_t, std::size_t> index;
  for (std::size_t i = 0; i < n; ++i) index[ids[i]] = i;
  // Adjacency in compressed rows.
  std::vector<std::size_t> degree(n + 1, 0);
  std::vector<std::pair<std::size_t, std::size_t>> edges;
  for (std::size_t k = 0; k < pairs.size(); k += 2) {
    const auto a = index.find(pairs[k]), b = index.find(pairs[k + 1]);
    if (a == index.end() || b == index.end()) throw std::invalid_argument("find_agglomerates: unknown id in a pair");
    edges.emplace_back(a->second, b->second);
    ++degree[a->second + 1];
    ++degree[b->second + 1];
  }
  for (std::size_t i = 0; i < n; ++i) degree[i + 1] += degree[i];
  std::vector<std::size_t> adj(degree[n]), fill(degree.begin(), degree.end() - 1);
  for (const auto& [a, b] : edges) {
    adj[fill[a]++] = b;
    adj[fill[b]++] = a;
  }
  // Breadth-first search; positions unwrapped along the edges by the minimum image.
  std::vector<char> seen(n, 0);
  std::vector<std::array<double, 3>> unwrapped(n);
  std::vector<Agglomerate> out;
  std::vector<std::size_t> queue;
  for (std::size_t start = 0; start < n; ++start) {
    if (seen[start]) continue;
    Agglomerate g;
    queue.assign(1, start);
    seen[start] = 1;
    unwrapped[start] = {position[3 * start], position[3 * start + 1], position[3 * start + 2]};
    for (std::size_t q = 0; q < queue.size(); ++q) {
      const std::size_t i = queue[q];
      g.ids.push_back(ids[i]);
      g.positions.push_back(unwrapped[i]);
      for (int a = 0; a < 3; ++a) g.centre[a] += unwrapped[i][a];
      for (std::size_t k = degree[i]; k < degree[i + 1]; ++k) {
        const std::size_t j = adj[k];
        if (seen[j]) continue;
        seen[j] = 1;
        for (int a = 0; a < 3; ++a) {
          double d = position[3 * j + a] - position[3 * i + a];
          if (periodic[a]) d -= box_size[a] * std::round(d / box_size[a]);
          unwrapped[j][a] = unwrapped[i][a] + d;
        }
        queue.push_back(j);
      }
    }
    for (int a = 0; a < 3; ++a) g.centre[a] /= double(g.ids.size());
    out.push_back(std::move(g));
  }
  std::stable_sort(out.begin(), out.end(),
                   [](const Agglomerate& a, const Agglomerate& b) { return a.ids.size() > b.ids.size(); });
  return out;
}

double distance_from_centreline(const std::array<double, 3>& x, const Centreline& line,
                                const std::array<double, 3>& box_size, const std::array<bool, 3>& periodic) {
  double d2 = 0;
  for (int a = 0; a < 3; ++a) {
    if (a == line.axis) continue;
    double d = x[a] - line.point[a];
    if (periodic[a]) d -= box_size[a] * std::round(d / box_size[a]);
    d2 += d * d;
  }
  return std::sqrt(d2);
}

AgglomerateReading read_agglomerate(const Agglomerate& g, const std::function<double(std::int64_t)>& radius_of,
                                    const std::function<bool(std::int64_t)>& touches_wall, const Centreline& line,
                                    const std::array<double, 3>& origin, const std::array<double, 3>& box_size,
                                    const std::array<bool, 3>& periodic) {
  AgglomerateReading out;
  std::array<double, 3> lo{}, hi{};
  for (std::size_t k = 0; k < g.ids.size(); ++k) {
    const double r = radius_of(g.ids[k]);
    const auto& x = g.positions[k];
    for (int a = 0; a < 3; ++a) {
      lo[a] = k == 0 ? x[a] - r : std::min(lo[a], x[a] - r);
      hi[a] = k == 0 ? x[a] + r : std::max(hi[a], x[a] + r);
    }
    const double d = distance_from_centreline(x, line, box_size, periodic);
    if (out.far_id < 0 || d > out.far_distance) out.far_id = g.ids[k], out.far_distance = d;
    if (out.near_id < 0 || d < out.near_distance) out.near_id = g.ids[k], out.near_distance = d;
    out.wall_members += touches_wall(g.ids[k]) ? 1 : 0;
  }
  for (int a = 0; a < 3; ++a) {
    double c = 0.5 * (lo[a] + hi[a]);
    if (periodic[a]) c -= box_size[a] * std::floor((c - origin[a]) / box_size[a]);
    out.box_centre[a] = c;
  }
  out.box_distance = distance_from_centreline(out.box_centre, line, box_size, periodic);
  return out;
}

}  // namespace coord
