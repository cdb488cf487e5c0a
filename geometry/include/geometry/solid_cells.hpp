// The fluid's solid cells from triangulated walls: every lattice cell whose centre lies on the
// solid side of the surfaces becomes solid (half-way bounce-back then puts the wall half a link
// from the fluid cells, a staircase for a wall not along the lattice). No sockets, no protobuf.
//
// Lattice: nx * ny * nz cells, C order [z][y][x] (index (z ny + y) nx + x, as the fluid's mask);
// cell (i, j, k) has its centre at origin + (i + 1/2, j + 1/2, k + 1/2) dx. Any length unit, the
// same for the surfaces, origin and dx.
//
// Method. The side of a point comes from its closest point on the surfaces and the angle-weighted
// pseudonormal of the feature that point lies on (J. A. Baerentzen and H. Aanaes, "Signed
// distance computation using the angle weighted pseudonormal", IEEE TVCG 11(3), 243-253, 2005:
// for a closed, oriented 2-manifold the sign of (p - c) . N is the side of p, c a closest point
// and N the pseudonormal of c's feature). Pseudonormals: a face's unit normal; an edge's, the sum of the
// unit normals of the faces sharing it; a vertex's, the sum of the unit normals of its faces, each
// weighted by the face's angle at the vertex. Edges and vertices are shared by index: the
// surfaces must be welded (geom::weld). Normals point into the fluid: (p - c) . N > 0 is fluid,
// <= 0 solid (a centre exactly on a wall is solid, as fluid::mark_solid_box's closed box).
//
//   1. Band: each triangle visits the cells whose centres can lie within 2 dx of it (its bounding
//      box grown by 2 dx, with the periodic images on periodic axes), and a cell keeps the
//      nearest triangle over all surfaces of the call and the side it gives.
//   2. Flood fill: the cells outside the band form regions (face neighbours, wrapping on periodic
//      axes). Two neighbouring centres dx apart on opposite sides of a surface would have a
//      point of it between them, within dx/2 of one of them: inside the band. So every region
//      lies on one side and takes the side of the band cells it touches. A region that touches no
//      band cell (no surface near the lattice) takes the side of a direct query of one cell.
//
// The surfaces of one call together bound the solid: the nearest one decides, so they must not
// cross each other. The function only sets flags (an existing solid cell stays solid): mark
// overlapping obstacles with one call each.
//
// On a periodic axis every surface counts with all its periodic images (one per period): a
// surface must not cross its own images (a wall across a periodic axis spans at most one
// period along it; the channel walls span it exactly). A closed surface larger than the period
// is therefore no obstacle around the lattice there but a set of walls through it.
//
// Open surfaces (a channel wall across a periodic box) end on the box faces, where no cell
// centre lies beyond them; their periodic images continue them (a wall that spans its axis's
// period exactly tiles with its images; at the seam the boundary edges take the one face's
// normal, right where the wall is flat across the seam, as the channel walls are). A cell whose
// closest point lies on an open edge elsewhere takes the side of the plane of the face at that
// edge (the surface continued flat as far as the band reaches). Beyond the band such a surface
// has no sides: a region of cells that touches both sides of the band is refused
// (std::invalid_argument naming the surface and the cell) rather than guessed.
//
// Cost: a few dozen operations per (triangle, cell of its grown bounding box) and one pass of
// the flood fill; about 17 bytes per cell of scratch memory.
#pragma once

#include "geometry/mesh.hpp"

#include <array>
#include <cstdint>
#include <vector>

namespace geom {

// Sets solid[cell] = 1 for every cell whose centre is on the solid side of `surfaces`. An empty
// mask is first resized to nx*ny*nz fluid cells. Throws std::invalid_argument for a size that is
// not positive, a mask of the wrong size, a dx not positive and finite, a non-finite origin, a
// surface with a problem (surface_problem, naming the surface), or a region without a side
// (above).
void mark_solid_surfaces(std::vector<std::uint8_t>& solid, int nx, int ny, int nz, const Vec3& origin, double dx,
                         const std::vector<Surface>& surfaces, std::array<bool, 3> periodic);

// A cell the surfaces may cut, with the share of its volume on their solid side.
struct CellFraction {
  std::int64_t cell;  // index in the mask's order
  double solid;       // in [0, 1]
};

// The cells whose centre lies within half a cell diagonal (sqrt(3)/2 dx) of a surface, ascending,
// each with the fraction of its points^3 sub-cell points (centres of a regular points^3
// subdivision) on the solid side, by the side rule above over the triangles within
// 3 sqrt(3)/2 dx of the centre (which hold the nearest triangle of every point of a cell the
// surface cuts). Cells farther from every surface lie wholly on one side (mark_solid_surfaces).
// The arguments as mark_solid_surfaces'; points in [1, 32].
std::vector<CellFraction> cut_cell_fractions(int nx, int ny, int nz, const Vec3& origin, double dx,
                                             const std::vector<Surface>& surfaces, std::array<bool, 3> periodic,
                                             int points);

}  // namespace geom
