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
    ObstacleView<Real> layout;  // the lookup grid and margin; its pointers unset

    // The view over these vectors (the CPU backend's).
    ObstacleView<Real> host_view() const {
        ObstacleView<Real> v = layout;
        v.shapes = shapes.data();
        v.triangles = triangles.data();
        v.bin_start = bin_start.data();
        v.bin_triangles = bin_triangles.data();
        v.lookup_start = lookup_start.data();
        v.lookup_ids = lookup_ids.data();
        return v;
    }
    std::size_t bytes() const {
        return shapes.size() * sizeof(ObstacleGeometry<Real>) + triangles.size() * sizeof(MeshTriangle) +
               (bin_start.size() + bin_triangles.size() + lookup_start.size() + lookup_ids.size()) * sizeof(unsigned);
    }
};

// Throws std::invalid_argument naming the obstacle (obstacle[k]) for a mesh without triangles, with
// a count of numbers that is not 9 per triangle, or with non-finite coordinates.
template <class Real>
ObstacleSet<Real> make_obstacle_set(const SceneConfig& scene);

}  // namespace sphcore
