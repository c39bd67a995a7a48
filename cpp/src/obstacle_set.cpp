// make_obstacle_set (obstacle_set.hpp): the obstacles' geometry, mesh triangles and bins, and the
// coarse lookup grid, for both backends from one compiled copy.
#include "sphcore/obstacle_set.hpp"
#include "sphcore/moving_obstacles.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <string>

namespace sphcore {
namespace {

struct Bounds {
    double lo[3], hi[3];
};

Bounds shape_bounds(const ObstacleShape& o) {
    Bounds b{};
    for (int k = 0; k < 3; ++k) {
        if (o.kind == kObstacleBox) { b.lo[k] = o.a[k]; b.hi[k] = o.b[k]; }
        else if (o.kind == kObstacleSphere) { b.lo[k] = o.a[k] - o.b[0]; b.hi[k] = o.a[k] + o.b[0]; }
        else {
            b.lo[k] = std::numeric_limits<double>::infinity();
            b.hi[k] = -b.lo[k];
            for (std::size_t v = std::size_t(k); v < o.triangles.size(); v += 3) {
                b.lo[k] = std::min(b.lo[k], o.triangles[v]);
                b.hi[k] = std::max(b.hi[k], o.triangles[v]);
            }
        }
    }
    return b;
}

void check_mesh(const ObstacleShape& o, std::size_t index) {
    const std::string name = "obstacle[" + std::to_string(index) + "]";
    if (o.triangles.empty() || o.triangles.size() % 9 != 0)
        throw std::invalid_argument(name + ": a mesh needs 9 coordinates per triangle (at least one), got " +
                                    std::to_string(o.triangles.size()));
    for (const double c : o.triangles)
        if (!std::isfinite(c)) throw std::invalid_argument(name + ": a mesh's coordinates must be finite");
}

double dot(const double* a, const double* b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

// The triangle (p, q, r) for the crossing test; false for one without area (no crossing can be
// told on it: its neighbours hold the surface).
bool make_triangle(const double* p, const double* q, const double* r, MeshTriangle& t) {
    for (int k = 0; k < 3; ++k) {
        t.a[k] = p[k];
        t.e1[k] = q[k] - p[k];
        t.e2[k] = r[k] - p[k];
    }
    const double n[3] = {t.e1[1] * t.e2[2] - t.e1[2] * t.e2[1], t.e1[2] * t.e2[0] - t.e1[0] * t.e2[2],
                         t.e1[0] * t.e2[1] - t.e1[1] * t.e2[0]};
    const double area2 = std::sqrt(dot(n, n));
    t.d11 = dot(t.e1, t.e1);
    t.d12 = dot(t.e1, t.e2);
    t.d22 = dot(t.e2, t.e2);
    const double det = t.d11 * t.d22 - t.d12 * t.d12;
    if (!(area2 > 1e-12 * (t.d11 + t.d22)) || !(det > 0.0)) return false;
    for (int k = 0; k < 3; ++k) t.n[k] = n[k] / area2;
    t.inv_det = 1.0 / det;
    return true;
}

// Cells [lo, hi] along each axis of a grid of `cells` cubes of edge 1 / inv_cell from origin that
// the range [a, b] overlaps, clamped to the grid; false if it misses the grid.
bool cell_range(const double* a, const double* b, const double* origin, double inv_cell, const int* cells, int* lo, int* hi) {
    for (int k = 0; k < 3; ++k) {
        const double u = (a[k] - origin[k]) * inv_cell, w = (b[k] - origin[k]) * inv_cell;
        if (w < 0.0 || u >= double(cells[k])) return false;
        lo[k] = u > 0.0 ? int(u) : 0;
        hi[k] = w < double(cells[k]) ? int(w) : cells[k] - 1;
    }
    return true;
}

// CSR lists: for each item, the cells it covers (visit(item, cell) enumerates them), grouped by
// cell with each cell's items in increasing item order.
template <class Visit>
void bucket(std::size_t items, std::size_t cells, Visit&& visit, std::vector<unsigned>& start, std::vector<unsigned>& ids) {
    start.assign(cells + 1, 0u);
    for (std::size_t i = 0; i < items; ++i) visit(i, [&](std::size_t c) { ++start[c + 1]; });
    for (std::size_t c = 0; c < cells; ++c) start[c + 1] += start[c];
    ids.resize(start[cells]);
    std::vector<unsigned> fill(start.begin(), start.end() - 1);
    for (std::size_t i = 0; i < items; ++i) visit(i, [&](std::size_t c) { ids[fill[c]++] = unsigned(i); });
}

template <class Visit>
void for_cells(const int* lo, const int* hi, const int* cells, Visit&& visit) {
    for (int z = lo[2]; z <= hi[2]; ++z)
        for (int y = lo[1]; y <= hi[1]; ++y)
            for (int x = lo[0]; x <= hi[0]; ++x)
                visit((std::size_t(z) * std::size_t(cells[1]) + std::size_t(y)) * std::size_t(cells[0]) + std::size_t(x));
}

constexpr int kMaxCellsPerAxis = 64;

void check_motion(const ObstacleShape& o, std::size_t index, const SceneConfig& s) {
    const Motion& m = o.motion;
    if (m.kind < kMotionNone || m.kind > kMotionLift)
        throw std::invalid_argument("obstacle[" + std::to_string(index) + "].motion: unknown kind " + std::to_string(m.kind));
    const std::size_t rows = s.motion_path.size() / std::size_t(kPathColumns);
    if (m.kind == kMotionPath && (s.motion_path.size() % std::size_t(kPathColumns) != 0 || m.path_first < 0 ||
                                  m.path_rows < 2 || std::size_t(m.path_first) + std::size_t(m.path_rows) > rows))
        throw std::invalid_argument("obstacle[" + std::to_string(index) + "].motion: its path rows " +
                                    std::to_string(m.path_first) + " + " + std::to_string(m.path_rows) +
                                    " lie outside the motion_path table's " + std::to_string(rows));
}

// A moving obstacle's boundary particles (those of scene.boundary_obstacle == index) on their own
// grid: counted into cells of their bounds at rest (x fastest), in the scene's order within a cell.
template <class Real>
void add_moving_points(const SceneConfig& s, std::size_t index, const std::vector<Real>& psi_over_m, ObstacleSet<Real>& set) {
    std::vector<std::size_t> mine;
    for (std::size_t b = 0; b < s.boundary_obstacle.size(); ++b)
        if (s.boundary_obstacle[b] == int(index)) mine.push_back(b);
    MovingGrid<Real> g{};
    double lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
    for (int a = 0; a < 3; ++a) {
        lo[a] = std::numeric_limits<double>::infinity();
        hi[a] = -lo[a];
        for (const std::size_t b : mine) {
            lo[a] = std::min(lo[a], s.boundary_particles[3 * b + a]);
            hi[a] = std::max(hi[a], s.boundary_particles[3 * b + a]);
        }
        if (mine.empty()) lo[a] = hi[a] = 0.0;
    }
    const double edge = cell_edge(s);
    g.origin = {Real(lo[0]), Real(lo[1]), Real(lo[2])};
    g.inv_cell = Real(1.0 / edge);
    std::size_t cells = 1;
    for (int a = 0; a < 3; ++a) {
        g.cells[a] = std::max(1, int(std::ceil((hi[a] - lo[a]) / edge)) + 1);
        cells *= std::size_t(g.cells[a]);
    }
    g.first_cell = unsigned(set.moving_start.empty() ? 0 : set.moving_start.size() - 1);
    g.first_point = unsigned(set.moving_points.size());
    std::vector<BoundaryPoint<Real>> points;
    for (const std::size_t b : mine)
        points.push_back({Real(s.boundary_particles[3 * b]), Real(s.boundary_particles[3 * b + 1]),
                          Real(s.boundary_particles[3 * b + 2]), psi_over_m.empty() ? Real(0) : psi_over_m[b]});
    std::vector<unsigned> start, ids;
    bucket(points.size(), cells, [&](std::size_t i, auto&& add) {
        int c[3];
        const Real xs[3] = {points[i].x, points[i].y, points[i].z}, os[3] = {g.origin.x, g.origin.y, g.origin.z};
        for (int a = 0; a < 3; ++a) c[a] = std::min(g.cells[a] - 1, std::max(0, int((xs[a] - os[a]) * g.inv_cell)));
        add((std::size_t(c[2]) * std::size_t(g.cells[1]) + std::size_t(c[1])) * std::size_t(g.cells[0]) + std::size_t(c[0]));
    }, start, ids);
    if (set.moving_start.empty()) set.moving_start.push_back(0u);
    for (std::size_t c = 1; c < start.size(); ++c) set.moving_start.push_back(start[c]);
    for (const unsigned i : ids) set.moving_points.push_back(points[i]);
    set.grids.push_back(g);
}

}  // namespace

template <class Real>
ObstacleSet<Real> make_obstacle_set(const SceneConfig& s, const std::vector<Real>& psi_over_m) {
    ObstacleSet<Real> set;
    const double h = s.smoothing_radius;
    std::vector<Bounds> reach(s.obstacles.size());
    for (std::size_t k = 0; k < s.obstacles.size(); ++k) {
        const ObstacleShape& o = s.obstacles[k];
        if (o.kind == kObstacleMesh) check_mesh(o, k);
        check_motion(o, k, s);
        const Bounds b = shape_bounds(o);
        ObstacleGeometry<Real> g{};
        g.kind = o.kind;
        g.moving = -1;
        if (o.motion.kind != kMotionNone) {
            g.moving = int(set.motions.size());
            set.moving_obstacle.push_back(int(k));
            set.motions.push_back(o.motion);
            add_moving_points(s, k, psi_over_m, set);
        }
        if (o.kind == kObstacleMesh) {
            g.a = {Real(b.lo[0]), Real(b.lo[1]), Real(b.lo[2])};
            g.b = {Real(b.hi[0]), Real(b.hi[1]), Real(b.hi[2])};
            // bins of edge h or more: at most kMaxCellsPerAxis along an axis and about four
            // triangles' worth of bins per triangle, over the bounds grown by a thousandth of h
            const std::size_t n_tri = o.triangles.size() / 9;
            const double pad = 1e-3 * h;
            double extent[3], largest = 0.0, volume = 1.0;
            for (int a = 0; a < 3; ++a) {
                extent[a] = b.hi[a] - b.lo[a] + 2.0 * pad;
                largest = std::max(largest, extent[a]);
                volume *= extent[a];
                g.bin_origin[a] = b.lo[a] - pad;
            }
            const double edge = std::max({h, largest / kMaxCellsPerAxis, std::cbrt(volume / double(4 * n_tri + 8))});
            g.inv_bin = 1.0 / edge;
            std::size_t bins = 1;
            for (int a = 0; a < 3; ++a) {
                g.bins[a] = std::max(1, int(std::ceil(extent[a] * g.inv_bin)));
                bins *= std::size_t(g.bins[a]);
            }
            g.first_bin = unsigned(set.bin_start.empty() ? 0 : set.bin_start.size() - 1);
            const unsigned first_triangle = unsigned(set.triangles.size());
            std::vector<Bounds> tri_bounds;
            for (std::size_t t = 0; t < n_tri; ++t) {
                const double* v = &o.triangles[9 * t];
                MeshTriangle m;
                if (!make_triangle(v, v + 3, v + 6, m)) continue;
                set.triangles.push_back(m);
                Bounds tb{};
                for (int a = 0; a < 3; ++a) {
                    tb.lo[a] = std::min({v[a], v[3 + a], v[6 + a]}) - pad;
                    tb.hi[a] = std::max({v[a], v[3 + a], v[6 + a]}) + pad;
                }
                tri_bounds.push_back(tb);
            }
            std::vector<unsigned> start, ids;
            bucket(tri_bounds.size(), bins, [&](std::size_t t, auto&& add) {
                int lo[3], hi[3];
                if (cell_range(tri_bounds[t].lo, tri_bounds[t].hi, g.bin_origin, g.inv_bin, g.bins, lo, hi))
                    for_cells(lo, hi, g.bins, add);
            }, start, ids);
            // appended to the shared arrays: bin c of this mesh starts at bin_start[first_bin + c]
            const unsigned offset = unsigned(set.bin_triangles.size());
            if (set.bin_start.empty()) set.bin_start.push_back(0u);
            for (std::size_t c = 1; c < start.size(); ++c) set.bin_start.push_back(offset + start[c]);
            for (const unsigned t : ids) set.bin_triangles.push_back(first_triangle + t);
        } else {
            g.a = {Real(o.a[0]), Real(o.a[1]), Real(o.a[2])};
            g.b = {Real(o.b[0]), Real(o.b[1]), Real(o.b[2])};
        }
        set.shapes.push_back(g);
        for (int a = 0; a < 3; ++a) {
            reach[k].lo[a] = b.lo[a] - kObstacleReach * h;
            reach[k].hi[a] = b.hi[a] + kObstacleReach * h;
        }
    }
    ObstacleView<Real>& v = set.layout;
    v.count = int(set.shapes.size());
    // the lookup grid over the box: cells of edge 4 h or more, at most kMaxCellsPerAxis along an axis
    double largest = 0.0;
    for (int a = 0; a < 3; ++a) largest = std::max(largest, s.box_max[a] - s.box_min[a]);
    const double edge = std::max(4.0 * h, largest / kMaxCellsPerAxis);
    v.lookup_inv_cell = 1.0 / edge;
    std::size_t cells = 1;
    for (int a = 0; a < 3; ++a) {
        v.lookup_origin[a] = s.box_min[a];
        v.lookup_cells[a] = std::max(1, int(std::ceil((s.box_max[a] - s.box_min[a]) * v.lookup_inv_cell)));
        cells *= std::size_t(v.lookup_cells[a]);
    }
    bucket(set.shapes.size(), cells, [&](std::size_t k, auto&& add) {
        int lo[3], hi[3];
        if (set.shapes[k].moving < 0 && cell_range(reach[k].lo, reach[k].hi, v.lookup_origin, v.lookup_inv_cell, v.lookup_cells, lo, hi))
            for_cells(lo, hi, v.lookup_cells, add);
    }, set.lookup_start, set.lookup_ids);
    // the margin: a thousandth of h, or 16 of Real's rounding steps at the box's largest coordinate
    double coordinate = 0.0;
    for (int a = 0; a < 3; ++a) coordinate = std::max({coordinate, std::fabs(s.box_min[a]), std::fabs(s.box_max[a])});
    v.mesh_margin = std::max(1e-3 * h, 16.0 * double(std::numeric_limits<Real>::epsilon()) * coordinate);
    // the moving bodies start at rest (the pose pass sets them at each step's start)
    v.moving_count = int(set.motions.size());
    set.motion_path = s.motion_path;
    BodyPose rest;
    pose_at_rest(rest);
    set.poses.assign(2 * set.motions.size(), rest);
    set.frames.resize(set.motions.size());
    for (std::size_t k = 0; k < set.motions.size(); ++k) set.frames[k] = body_frame<Real>(set.motions[k], rest);
    return set;
}

template ObstacleSet<float> make_obstacle_set<float>(const SceneConfig&, const std::vector<float>&);
template ObstacleSet<double> make_obstacle_set<double>(const SceneConfig&, const std::vector<double>&);

}  // namespace sphcore
