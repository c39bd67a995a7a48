// The obstacles as both backends keep them (params.hpp: ObstacleGeometry, MeshTriangle,
// ObstacleView): built once on the host from the scene's shapes, by one function compiled once
// (cpp/src/obstacle_set.cpp, without floating-point contraction), so that the CPU's copy and the
// one the CUDA backend uploads are the same bits.
#pragma once

#include <cstddef>
#include <vector>

#include "params.hpp"

namespace sphcore {

template <class Real>
struct ObstacleSet {
    std::vector<ObstacleGeometry<Real>> shapes;
    std::vector<MeshTriangle> triangles;
    std::vector<unsigned> bin_start, bin_triangles;
    std::vector<unsigned> lookup_start, lookup_ids;
    // the moving obstacles (ObstacleView): poses and frames start at rest
    std::vector<int> moving_obstacle;
    std::vector<Motion> motions;
    std::vector<double> motion_path;
    std::vector<BodyPose> poses;
    std::vector<BodyFrame<Real>> frames;
    std::vector<MovingGrid<Real>> grids;
    std::vector<unsigned> moving_start;
    std::vector<BoundaryPoint<Real>> moving_points;
    ObstacleView<Real> layout;  // the lookup grid, the margin and the counts; its pointers unset

    // The view over these vectors (the CPU backend's; its pose pass writes poses and frames).
    ObstacleView<Real> host_view() {
        ObstacleView<Real> v = layout;
        v.shapes = shapes.data();
        v.triangles = triangles.data();
        v.bin_start = bin_start.data();
        v.bin_triangles = bin_triangles.data();
        v.lookup_start = lookup_start.data();
        v.lookup_ids = lookup_ids.data();
        v.moving_obstacle = moving_obstacle.data();
        v.motions = motions.data();
        v.motion_path = motion_path.data();
        v.poses = poses.data();
        v.frames = frames.data();
        v.grids = grids.data();
        v.moving_start = moving_start.data();
        v.moving_points = moving_points.data();
        return v;
    }
    std::size_t bytes() const {
        return shapes.size() * sizeof(ObstacleGeometry<Real>) + triangles.size() * sizeof(MeshTriangle) +
               (bin_start.size() + bin_triangles.size() + lookup_start.size() + lookup_ids.size() +
                moving_start.size()) * sizeof(unsigned) +
               moving_obstacle.size() * sizeof(int) + motions.size() * sizeof(Motion) +
               motion_path.size() * sizeof(double) + poses.size() * sizeof(BodyPose) +
               frames.size() * sizeof(BodyFrame<Real>) + grids.size() * sizeof(MovingGrid<Real>) +
               moving_points.size() * sizeof(BoundaryPoint<Real>);
    }
};

// psi_over_m: Psi_b / m of every boundary particle, in the scene's order (boundary.hpp), for the
// moving obstacles' own (scene.boundary_obstacle says whose each is); empty without boundary
// particles. Throws std::invalid_argument naming the obstacle (obstacle[k]) for a mesh without
// triangles, with a count of numbers that is not 9 per triangle, or with non-finite coordinates,
// and for a motion whose path rows lie outside scene.motion_path.
template <class Real>
ObstacleSet<Real> make_obstacle_set(const SceneConfig& scene, const std::vector<Real>& psi_over_m = {});

}  // namespace sphcore
