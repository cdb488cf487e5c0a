// The curved channels of the paper's section 4.2 (Wang et al. 2023, Table 6) as two triangulated
// walls. No sockets, no protobuf.
//
// The paper gives the aperture (20 um), the period along the flow x (130 um), the width in y
// (30 um, fluid periodic in x and y) and the open angles alpha = 60, 90, 120, 180 degrees; the
// figure with the exact shape (Fig. S8) is not available. Our reading, also in docs/geometry.md:
//
//   - The channel is a 2-D profile in the x-z plane extruded along y over the width.
//   - Its centreline, per period, is a straight part along x of length period/2 and a V-shaped
//     bend over the other period/2: a descending leg and an ascending leg, each spanning
//     period/4 in x and inclined at theta = 90 - alpha/2 degrees to x, so that the open angle
//     between the legs at the bottom of the V is alpha (alpha = 180: theta = 0, a straight slot).
//   - The straight part straddles the periodic boundary: with x measured from origin.x, the
//     centreline is straight on [0, P/4], descends on [P/4, P/2], ascends on [P/2, 3P/4] and is
//     straight again on [3P/4, P] (P the period). It returns to the same z at x = 0 and x = P, and
//     the walls are flat there, so copies of the period tile without a step or a kink.
//   - The walls are the centreline offset by -aperture/2 (lower) and +aperture/2 (upper)
//     perpendicular to each straight segment, with mitred corners (the offset lines of adjacent
//     segments meet at their intersection). The aperture is therefore exact wherever the foot of
//     the perpendicular lies on a segment's offset; at the inner side of a corner the wall is a
//     little farther from the corner's centreline vertex (h / cos(phi/2), phi the turn, h half
//     the aperture).
//
// Derived figures (h = aperture/2, theta as above):
//   depth of the V's centreline below the straight part  d = (P/4) tan(theta);
//   area of the fluid profile per period (x-z)            A = aperture * (P/2 + P/(2 cos theta))
//     (each segment's strip between its mitre lines is a trapezoid of area aperture times the
//     segment's centreline length);
//   the inner wall of the V (the upper wall) keeps legs of x-span P/4 - h tan(theta/2), which
//     folds over (vanishes) at tan(theta/2) = P/(2 aperture), i.e. for
//       alpha <= 180 - 4 atan(P / (2 aperture)) degrees
//     (no limit above 0 when P >= 2 aperture; the Table 6 sizes never fold).
//
// Units: whatever the spec is in (SI metres in a scene; the tests also use cell units).
#pragma once

#include "geometry/mesh.hpp"

#include <Eigen/Core>

#include <array>
#include <string>
#include <vector>

namespace geom {

struct ChannelSpec {
  double aperture = 0;          // perpendicular distance between the walls, > 0
  double period = 0;            // length of one period along the flow x, > 0
  double width = 0;             // extent along y, > 0
  double open_angle_deg = 180;  // alpha, in (0, 180]; above min_open_angle_deg as well
  Vec3 origin{0, 0, 0};         // lower corner of the box the channel is built in
};

struct Channel {
  // [0] "lower" (its solid below it), [1] "upper" (its solid above it); normals into the channel.
  // Each is the wall's x-z polyline (5 points, x from origin.x to origin.x + period exactly)
  // extruded over y in [origin.y, origin.y + width]: 2 triangles per segment, 8 per wall.
  std::array<Surface, 2> walls;
  // period x width x height. The height holds the profile (from the lowest point of the lower
  // wall, the bottom of its V, to the upper wall's straight part) plus one aperture of solid
  // below and one above: d + h / cos(theta) + h + 2 aperture.
  Vec3 box_size{0, 0, 0};
  // The centreline's corners in the mid-plane y = origin.y + width/2: x = 0, P/4, P/2, 3P/4, P
  // from origin.x; the straight part at z = origin.z + aperture + d + h / cos(theta).
  std::array<Vec3, 5> centreline;
};

// The smallest open angle (degrees) at which the upper wall's legs keep a positive length, 0
// when P >= 2 aperture; make_channel refuses alpha <= this.
double min_open_angle_deg(double aperture, double period);

// Throws std::invalid_argument naming the ChannelSpec member for aperture, period or width not
// positive and finite, a non-finite origin, an open angle outside (0, 180] or at/below
// min_open_angle_deg (the message names the limit).
Channel make_channel(const ChannelSpec& spec);

// A polyline in the x-z plane (points (x, z)) extruded over y in [y0, y1]: 2 triangles per
// segment. fluid_on_left: the normals point to the left of the direction of travel, n = (-t_z,
// t_x) for a segment direction (t_x, t_z) (+z for a segment along +x); otherwise to the right.
Surface extruded_polyline(std::string name, const std::vector<Eigen::Vector2d>& xz, double y0, double y1,
                          bool fluid_on_left);

}  // namespace geom
