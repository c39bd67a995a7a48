// The scene's constants as the stage bodies see them, in the solver's precision, with the
// kernel prefactors and the grid geometry precomputed once.
#pragma once

#include <cmath>
#include <cstdio>
#include <cstdint>
#include <limits>
#include <stdexcept>
#include <string>
#include <vector>

#include "kernels.hpp"
#include "motion.hpp"
#include "pressure_solver.hpp"

namespace sphcore {

// A solid obstacle (effects.hpp: obstacles): a box (a = min corner, b = max corner), a sphere
// (a = centre, b[0] = radius) or a triangle mesh (triangles: 9 numbers each, the vertices in scene
// coordinates, counter-clockwise seen from outside; open meshes such as plates are allowed), at
// rest where the scene puts it, or moving on a prescribed path from there (motion.hpp).
enum ObstacleKind : int { kObstacleBox = 0, kObstacleSphere = 1, kObstacleMesh = 2 };
struct ObstacleShape {
    int kind = kObstacleBox;
    double a[3] = {0, 0, 0}, b[3] = {0, 0, 0};
    std::vector<double> triangles;  // mesh
    Motion motion;                  // kind kMotionNone: static
};

// Foam's parameters (foam.hpp). Each is a field of the scene's [foam] table, declared with its
// default and meaning in python/sphcore/scene_fields.py; tests/test_scene_fields.py holds these
// defaults equal to the table's.
struct FoamConfig {
    double trapped_air[2] = {5.0, 20.0};   // [m/s]
    double wave_crest[2] = {2.0, 8.0};     // [1]
    double speed[2] = {0.5, 2.0};          // kinetic energy's thresholds, as speeds [m/s]
    double trapped_air_rate = 2000.0;      // [1/s]
    double wave_crest_rate = 2000.0;       // [1/s]
    double lifetime[2] = {1.0, 3.0};       // [s]
    double buoyancy = 10.0;
    double drag = 0.5;
    double surface_normal_min = 0.2;
    int spray_below = 6, bubble_above = 20;
    unsigned capacity = 1u << 18;
};

// What the Python scene hands to a backend (SI units, always double). Each member is fed by fields of
// python/sphcore/scene_fields.py's table, whose defaults these equal (tests/test_scene_fields.py).
struct SceneConfig {
    double rest_density = 1000.0;   // rho0 [kg/m^3]
    double gas_constant = 200.0;    // k in p = k (rho - rho0) [m^2/s^2]
    double tait_sound_speed = 0.0;  // > 0: Tait's equation of state with this c0 [m/s] instead (stages.hpp)
    double viscosity = 3.5;         // mu [Pa s]
    double particle_mass = 0.001;   // m [kg]
    double smoothing_radius = 0.02; // h [m]
    double time_step = 0.0005;      // dt [s]
    double gravity[3] = {0.0, -9.81, 0.0};
    double wall_damping = -0.3;     // velocity factor applied to the wall-normal component
    bool walls = true;
    bool analytic_walls = false;    // the walls' share of density and pressure (stages.hpp)
    double box_min[3] = {0.0, 0.0, 0.0};
    double box_max[3] = {1.0, 1.0, 1.0};
    bool clamp_negative_pressure = false;  // p = max(p, 0): no tensile (attracting) pressure
    double artificial_viscosity = 0.0;     // Monaghan's alpha (effects.hpp)
    double xsph = 0.0;                     // XSPH's epsilon (effects.hpp)
    double surface_tension = 0.0;          // Akinci's gamma (effects.hpp)
    unsigned effects = 1;                  // effects.hpp's mask (default: viscosity, the seed's)
    std::vector<ObstacleShape> obstacles;  // no fluid particle enters one
    std::vector<double> boundary_particles;  // 3 per particle: the obstacles' sampled surfaces
    // the obstacle each boundary particle samples (empty: all static; -1: the walls', with
    // wall_boundary = "particles"), and the moving obstacles' path keyframes (kPathColumns a row)
    std::vector<int> boundary_obstacle;
    std::vector<double> motion_path;
    FoamConfig foam;                       // used when effects has kFoam
    bool adaptive = false;                 // time step from the limits below (time_step is then the largest)
    double cfl_factor = 0.4;               // dt <= cfl_factor h / (c + v_max)
    double viscous_factor = 0.125;         // dt <= viscous_factor h^2 rho0 / mu
    double force_factor = 0.25;            // dt <= force_factor sqrt(h / a_max)
    std::int64_t check_every = 100;         // CUDA: steps between checks for non-finite state
    // The pressure solver (pressure_solver.hpp); the dfsph_* settings are DFSPH's (dfsph.hpp)
    PressureSolverKind pressure_solver = PressureSolverKind::Wcsph;
    double dfsph_density_tolerance = 1e-3;     // mean predicted density error / rho0
    double dfsph_divergence_tolerance = 1e-3;  // mean density change over one step / rho0
    int dfsph_max_iterations = 100;            // per solve and step
    bool dfsph_divergence_free = true;         // the divergence solve at each step's start
    double dfsph_recompression = 0.03;         // of the density deficit the divergence solve lets back a step
};

// The cell edge is h enlarged by 1/1024: the cell of x is computed as (x - origin) / cell with
// rounding, and two points closer than h must never land two cells apart. The slack covers the
// rounding of that coordinate (a few ulps) up to thousands of cells along an axis in float.
constexpr double kCellOversize = 1.0 + 1.0 / 1024.0;

inline double cell_edge(const SceneConfig& s) { return s.smoothing_radius * kCellOversize; }

// Columns along x: each cell is split into kSubCells columns (a power of two, so that the column of
// x and its cell agree exactly). Particles are sorted by column, i.e. by (cell, column, id): the
// particles of any x range of a row of cells, to a column's width, are then one contiguous run,
// found with two lookups (grid.hpp prunes neighbour rows with it). The grid's cell starts are kept
// per column.
constexpr int kSubCellBits = 2;
constexpr int kSubCells = 1 << kSubCellBits;
// The grid's cell starts are kept per column in one of two layouts (grid.hpp: CellStarts; built by
// cell_list.hpp), with the same sort order and the same rows, so the same results to the bit:
//  - dense: a start for every column of the box, for grids of at most kMaxDenseGridCells cells
//    (4 B a column, 64 MiB at most): one load a lookup, and a scan of the box each step;
//  - tiled: starts only for the tiles (kTileCells cells of a row of keys) that hold particles,
//    found through a hash table: memory and work follow the particles, not the box.
// SPHCORE_GRID=dense or tiled forces one (tests; dense only where the grid fits it).
constexpr std::int64_t kMaxDenseGridCells = std::int64_t(1) << 22;
// Largest grid, in cells: its sort keys (columns, kSubCells a cell) are 64-bit, with room above for
// the tile table's empty mark; and each axis's cells, in columns, fit an int.
constexpr std::int64_t kMaxGridCells = std::int64_t(1) << 60;
constexpr std::int64_t kMaxAxisCells = std::int64_t(1) << 28;

// Uniform grid, cell edge = cell_edge() (just over h), over the box. Cells are numbered x fastest, so the three cells
// (cx-1..cx+1, cy, cz) of a neighbourhood row are contiguous in cell order.
struct GridShape {
    int nx, ny, nz;
    std::int64_t cells() const { return std::int64_t(nx) * ny * nz; }
    std::int64_t columns() const { return cells() * kSubCells; }  // the sort's keys
};

inline GridShape make_grid_shape(const SceneConfig& s) {
    GridShape g{};
    int* dims[3] = {&g.nx, &g.ny, &g.nz};
    double cells = 1.0;
    bool axis_too_long = false;
    for (int a = 0; a < 3; ++a) {
        const double n = std::ceil((s.box_max[a] - s.box_min[a]) / cell_edge(s));
        axis_too_long = axis_too_long || !(n <= double(kMaxAxisCells));  // also NaN
        *dims[a] = !(n >= 1.0) ? 1 : (n > double(kMaxAxisCells) ? int(kMaxAxisCells) : int(n));
        cells *= n < 1.0 ? 1.0 : n;
    }
    if (axis_too_long || !(cells <= double(kMaxGridCells))) {
        char msg[400];
        std::snprintf(msg, sizeof msg,
                      "field 'smoothing_radius' = %g m makes %.3g grid cells over the box "
                      "(cell edge h (1 + 1/1024)); the grid's 64-bit keys hold at most %.3g cells, and %lld along an axis: "
                      "shrink the box or raise smoothing_radius",
                      s.smoothing_radius, cells, double(kMaxGridCells), static_cast<long long>(kMaxAxisCells));
        throw std::invalid_argument(msg);
    }
    return g;
}

// The obstacles as the stage bodies see them (obstacle_set.hpp builds them, the same for both
// backends; each backend points an ObstacleView at its copy). One obstacle:
template <class Real>
struct ObstacleGeometry {
    int kind;
    Vec3<Real> a, b;  // box and sphere: as ObstacleShape; mesh: its bounds (all: at rest)
    int moving;       // its index among the moving obstacles (ObstacleView), or -1: static
    // mesh: its triangles binned on a grid of bins[0] x bins[1] x bins[2] cubes of edge 1 / inv_bin
    // from bin_origin (x fastest); bin c's are bin_triangles[bin_start[first_bin + c] ..
    // bin_start[first_bin + c + 1]) (indices into ObstacleView::triangles)
    unsigned first_bin;
    int bins[3];
    double bin_origin[3], inv_bin;
};

// A boundary particle of a moving obstacle, where it sits with the body at rest, and its Psi_b / m.
template <class Real>
struct BoundaryPoint {
    Real x, y, z, psi_over_m;
};

// A moving obstacle's boundary particles on a grid of its own, over their bounds at rest (cells
// of edge cell_edge(), x fastest): cell c's are points[first_point + start[first_cell + c] ..
// first_point + start[first_cell + c + 1]). Its neighbours are found in the body's frame, where
// they do not move (distances are the same in both frames).
template <class Real>
struct MovingGrid {
    Vec3<Real> origin;
    Real inv_cell;
    int cells[3];
    unsigned first_cell, first_point;
};

// A moving obstacle's frame at the start of the step, in Real, for the pair terms (the pose pass,
// stages.hpp, writes it): a scene point x is at local = to_local x + offset in the body at rest
// (to_local = R^T, offset = c - R^T (c + d)); a body point at rest position b moves with
// R (velocity_local + omega_local x (b - c)), velocity_local = R^T d', omega_local = R^T omega.
template <class Real>
struct BodyFrame {
    Real to_local[3][3], to_world[3][3];
    Vec3<Real> offset, pivot, velocity_local, omega_local;
};

// A mesh triangle as the crossing test uses it (effects.hpp, mesh_crossing), in double: its first
// vertex a, edges e1 = b - a and e2 = c - a, unit normal n (right-handed: out of a closed body), and
// the barycentric solve's e1.e1, e1.e2, e2.e2 and 1 / (e1.e1 e2.e2 - (e1.e2)^2).
struct MeshTriangle {
    double a[3], e1[3], e2[3], n[3];
    double d11, d12, d22, inv_det;
};

// All obstacles, and which of the static ones can hold a point: a coarse grid over the box whose
// cell c lists the static obstacles whose bounds, grown by kObstacleReach smoothing radii, overlap
// it, in increasing index: lookup_ids[lookup_start[c] .. lookup_start[c + 1]). A particle that
// ends a step in cell c can only have entered (or crossed a mesh of) those, as long as a step
// moves it less than the reach. The moving ones, moving_count of them, each particle tests in its
// body's frame (few bodies move in a scene: a paddle, a gate, a stirrer).
constexpr double kObstacleReach = 2.0;
template <class Real>
struct ObstacleView {
    int count = 0;
    const ObstacleGeometry<Real>* shapes = nullptr;
    const MeshTriangle* triangles = nullptr;
    const unsigned* bin_start = nullptr;
    const unsigned* bin_triangles = nullptr;
    double lookup_origin[3] = {0, 0, 0}, lookup_inv_cell = 0;
    int lookup_cells[3] = {1, 1, 1};
    const unsigned* lookup_start = nullptr;
    const unsigned* lookup_ids = nullptr;
    int moving_count = 0;
    const int* moving_obstacle = nullptr;      // each moving body's obstacle index
    const Motion* motions = nullptr;           // each moving body's motion (motion.hpp)
    const double* motion_path = nullptr;       // their paths' keyframes
    BodyPose* poses = nullptr;                 // 2 a body: at the step's start and its end (the pose pass's)
    BodyFrame<Real>* frames = nullptr;         // a body: the start's, for the pair terms (the pose pass's)
    const MovingGrid<Real>* grids = nullptr;   // a body: its boundary particles' grid
    const unsigned* moving_start = nullptr;    // the grids' cell starts
    const BoundaryPoint<Real>* moving_points = nullptr;
    // how far a particle stopped at a mesh's surface is put off it, on the side it came from: far
    // enough that the position's rounding to Real keeps it there
    double mesh_margin = 0;
};

template <class Real>
struct SimParams {
    KernelCoeffs<Real> kernel;
    Real mass, rest_density, gas_constant, viscosity, dt, wall_damping;
    // the fluid pair force's constants (stages.hpp, force_term): -m times grad W_spiky's, and
    // mu m times lap W_viscosity's
    Real pair_pressure_scale, pair_viscous_scale;
    Vec3<Real> gravity, box_min, box_max;
    bool walls;
    bool analytic_walls;
    Real wall_inv_h;  // 1 / h, for the analytic walls
    bool clamp_negative_pressure;
    Real tait_b;  // Tait's B = rho0 c0^2 / 7 [Pa]; 0: the linear equation of state
    // artificial viscosity: alpha c h (0: off) and the 0.01 h^2 that keeps its 1 / r^2 finite
    Real av_alpha_c_h, av_eps_h2;
    Real xsph_epsilon_m;  // XSPH: epsilon m
    // surface tension: the normals' h m, and -2 gamma rho0
    Real normal_scale, minus_2_gamma_rho0;
    // obstacles: their geometry, and the viscous factor mu / rho0 of the no-slip boundary particles
    ObstacleView<Real> obstacles;  // empty until the backend binds its copy (obstacle_set.hpp)
    Real boundary_viscosity;
    // time-step limits (stages.hpp: step_limit)
    Real cfl_factor, viscous_factor, force_factor;
    // c (1 + 1.2 alpha): the linear EOS's speed of sound c = sqrt(k), raised by artificial
    // viscosity alpha to the signal speed of Monaghan 1992, eq. 4.12
    Real cfl_sound_speed;
    // What the pressure solver asks of the shared passes (PressureSolverPasses, pressure_solver.hpp):
    // the density pass sets no pressure from the equation of state, the force pass predicts
    bool solves_pressure;
    // DFSPH (dfsph.hpp): the smallest factor denominator taken as a neighbourhood (below it
    // alpha = 0); tolerances; iterations per solve
    Real dfsph_min_denominator;
    Real dfsph_density_tolerance, dfsph_divergence_tolerance;
    int dfsph_max_iterations;
    bool dfsph_divergence_free;
    Real dfsph_recompression;
    // grid
    Vec3<Real> grid_origin;
    Real inv_cell, inv_column;  // 1 / cell edge, kSubCells / cell edge
    int nx, ny, nz;             // cells along each axis
    int columns;                // columns along x: nx kSubCells
};

// The box faces in Real, rounded inwards: a particle put on a face is inside the scene's box.
template <class Real>
Real round_up(double v) {
    Real r = Real(v);
    return double(r) < v ? std::nextafter(r, std::numeric_limits<Real>::infinity()) : r;
}
template <class Real>
Real round_down(double v) {
    Real r = Real(v);
    return double(r) > v ? std::nextafter(r, -std::numeric_limits<Real>::infinity()) : r;
}

template <class Real>
SimParams<Real> make_params(const SceneConfig& s) {
    SimParams<Real> p{};
    p.kernel = make_kernel_coeffs<Real>(s.smoothing_radius);
    p.mass = Real(s.particle_mass);
    p.rest_density = Real(s.rest_density);
    p.gas_constant = Real(s.gas_constant);
    p.viscosity = Real(s.viscosity);
    p.pair_pressure_scale = Real(spiky_constant(s.particle_mass, s.smoothing_radius));  // -m (-45 / (pi h^6))
    p.pair_viscous_scale = Real(spiky_constant(s.viscosity * s.particle_mass, s.smoothing_radius));
    p.dt = Real(s.time_step);
    p.wall_damping = Real(s.wall_damping);
    p.gravity = {Real(s.gravity[0]), Real(s.gravity[1]), Real(s.gravity[2])};
    p.box_min = {round_up<Real>(s.box_min[0]), round_up<Real>(s.box_min[1]), round_up<Real>(s.box_min[2])};
    p.box_max = {round_down<Real>(s.box_max[0]), round_down<Real>(s.box_max[1]), round_down<Real>(s.box_max[2])};
    p.walls = s.walls;
    p.analytic_walls = s.walls && s.analytic_walls;
    p.wall_inv_h = Real(1.0 / s.smoothing_radius);
    p.clamp_negative_pressure = s.clamp_negative_pressure;
    p.tait_b = Real(s.tait_sound_speed > 0.0 ? s.rest_density * s.tait_sound_speed * s.tait_sound_speed / 7.0 : 0.0);
    // the speed of sound at rest density: linear, c^2 = dp/drho = k; Tait, c0
    const double c = s.tait_sound_speed > 0.0 ? s.tait_sound_speed : std::sqrt(s.gas_constant);
    p.av_alpha_c_h = Real(s.artificial_viscosity * c * s.smoothing_radius);
    p.av_eps_h2 = Real(0.01 * s.smoothing_radius * s.smoothing_radius);
    p.xsph_epsilon_m = Real(s.xsph * s.particle_mass);
    p.normal_scale = Real(s.smoothing_radius * s.particle_mass);
    p.minus_2_gamma_rho0 = Real(-2.0 * s.surface_tension * s.rest_density);
    p.boundary_viscosity = Real(s.viscosity / s.rest_density);
    // A solver without an equation of state has no sound speed: the CFL limit keeps only the flow
    // speed and artificial viscosity's share of the signal speed
    const PressureSolverPasses passes = pressure_solver_info(s.pressure_solver).passes;
    p.cfl_sound_speed = Real(c * ((passes.solves_pressure ? 0.0 : 1.0) + 1.2 * s.artificial_viscosity));
    p.solves_pressure = passes.solves_pressure;
    // 1e-6 (m G)^2, G = 45 / (pi h^4) the largest |grad W_spiky| (at r -> 0)
    const double h = s.smoothing_radius, grad_max = 45.0 / (kPi * h * h * h * h);
    p.dfsph_min_denominator = Real(1e-6 * (s.particle_mass * grad_max) * (s.particle_mass * grad_max));
    p.dfsph_density_tolerance = Real(s.dfsph_density_tolerance);
    p.dfsph_divergence_tolerance = Real(s.dfsph_divergence_tolerance);
    p.dfsph_max_iterations = s.dfsph_max_iterations;
    p.dfsph_divergence_free = s.dfsph_divergence_free;
    p.dfsph_recompression = Real(s.dfsph_recompression);
    p.cfl_factor = Real(s.cfl_factor);
    p.viscous_factor = Real(s.viscous_factor);
    p.force_factor = Real(s.force_factor);
    const GridShape g = make_grid_shape(s);
    p.grid_origin = p.box_min;
    p.inv_cell = Real(1.0 / cell_edge(s));
    p.inv_column = p.inv_cell * Real(kSubCells);  // exact: a power of two
    p.nx = g.nx;
    p.ny = g.ny;
    p.nz = g.nz;
    p.columns = g.nx * kSubCells;
    return p;
}

}  // namespace sphcore
