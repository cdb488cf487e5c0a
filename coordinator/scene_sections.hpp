// The sections of a scene, resolved one by one in parse_scene's order (scene.cpp). Each reads
// its part of r.scene, checks it (throwing InputError with file, line and field) and fills its
// part of the ResolvedScene, using what the earlier sections resolved. Internal to scene*.cpp.
#pragma once

#include "scene.hpp"
#include "scene_where.hpp"

namespace coord {

// scene_domain.cpp: the box, its periodicity and gravity; the obstacles on the lattice.
void resolve_domain(const Where& root, ResolvedScene& r);
void resolve_obstacles(const Where& root, ResolvedScene& r);

// scene_geometry.cpp: the geometry's surfaces (STL files, the generated channel), checked; fills
// r.surfaces.
void resolve_geometry(const Where& root, ResolvedScene& r);
// The first surface (r.surfaces, then r.obstacle_surfaces) that a sphere at x of the radius cuts,
// as "surface 'NAME' (triangle N, d m from the centre)", or nullopt. Triangles are binned once.
class SurfaceClearance {
 public:
  SurfaceClearance(const ResolvedScene& r, double max_radius);
  std::optional<std::string> cut(const std::array<double, 3>& x, double radius) const;

 private:
  struct Entry {
    const geom::Surface* surface;
    std::uint32_t triangle;
  };
  std::array<double, 3> lo_{}, inv_cell_{};
  std::array<int, 3> cells_{1, 1, 1};
  std::vector<std::vector<Entry>> bins_;
};

// scene_time.cpp: the sub-step count and the server timeout (before the fluid); the coupling step
// of a scene without fluid; the run length (after the fluid, which sets the step).
void resolve_time_settings(const Where& root, ResolvedScene& r);
void resolve_step_without_fluid(const Where& root, ResolvedScene& r);
void resolve_run_length(const Where& root, ResolvedScene& r);
// The inputs the coupling step is made of, for require_in_range: time.dt without a fluid,
// fluid.dt, or fluid.tau, fluid.dx and fluid.kinematic_viscosity (dt = (tau - 1/2) dx^2 / (3 nu)).
std::vector<Factor> dt_factors(const Where& root, const ResolvedScene& r);

// scene_fluid.cpp: the lattice (tau, dt, size, forcing, IMB options), its obstacles and the
// expected flow; sets r.dt.
void resolve_fluid(const Where& root, ResolvedScene& r);

// Planes as the particles meet them: (a point, the unit normal into the free side).
using PlaneList = std::vector<std::pair<std::array<double, 3>, std::array<double, 3>>>;

// scene_particles.cpp: what a sphere at x of the radius meets at the start (a closed box face,
// a particles.wall or half-space plane, a surface, inside an obstacle box or a solid cell), as the
// message the scene gives, or nullopt; the particle list's check and particles.fill's.
std::optional<std::string> sphere_obstructed(const ResolvedScene& r, const PlaneList& planes,
                                             const SurfaceClearance* clearance, const std::array<double, 3>& x,
                                             double radius);

// scene_fill.cpp: the particles of particles.fill placed and appended to r.scene's particle list
// (r.listed_particles: those listed before them; r.filled_by: the fill of each placed one).
void resolve_fills(const Where& wp, const PlaneList& planes, ResolvedScene& r);

// scene_particles.cpp: the contact model and its parameters, the walls, the particles and the
// DEM step against the contact time; fills r.dem.
void resolve_particles(const Where& root, ResolvedScene& r);

// scene_output.cpp: the output intervals; the duct comparison plane (after the refusals below).
void resolve_output(const Where& root, ResolvedScene& r);
void resolve_duct_error_plane(const Where& root, ResolvedScene& r);

// scene_stability.cpp: the limits of the instability checks; then the set-ups those checks would
// stop at once, refused before any server starts.
void resolve_stability(const Where& root, ResolvedScene& r);
void refuse_unstable_start(const Where& root, ResolvedScene& r);

}  // namespace coord
