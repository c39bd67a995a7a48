// The fluid stage's host side (fluid.cuh): the obstacles' boundary particles' and geometry's upload and the size
// of the neighbour masks. Its kernels and launches: fluid_kernels.cuh, compiled by fluid_float.cu
// and fluid_double.cu.
#include <cstddef>
#include <vector>

#include "fluid.cuh"
#include "pair_walk.cuh"

namespace sphcore::gpu {

std::size_t neighbour_mask_bytes(std::size_t n, bool wide) {
    return n * sizeof(unsigned) *
           (wide ? kSumLanes * ParticleThreads<kSumLanes>::kMaskWords : ParticleThreads<1>::kMaskWords);
}

template <class Real>
void BoundaryMemory<Real>::upload(const BoundaryParticles<Real>& b) {
    std::vector<Real4<Real>> packed(b.size());
    for (std::size_t k = 0; k < b.size(); ++k) packed[k] = {b.x[k], b.y[k], b.z[k], b.psi_over_m[k]};
    x.allocate(packed.size());
    const std::vector<unsigned>& starts = b.cells.starts();
    const std::vector<TileEntry>& table = b.cells.table();
    cell_start.allocate(starts.size());
    tiles.allocate(b.cells.tiled() ? table.size() : 0);
    if (!packed.empty())
        CUDA_CHECK(cudaMemcpy(x.get(), packed.data(), packed.size() * sizeof(Real4<Real>), cudaMemcpyHostToDevice));
    CUDA_CHECK(cudaMemcpy(cell_start.get(), starts.data(), starts.size() * sizeof(unsigned), cudaMemcpyHostToDevice));
    if (tiles.size())
        CUDA_CHECK(cudaMemcpy(tiles.get(), table.data(), table.size() * sizeof(TileEntry), cudaMemcpyHostToDevice));
}

namespace {
template <class T>
void upload_vector(DeviceBuffer<T>& buffer, const std::vector<T>& v) {
    buffer.allocate(v.size());
    if (!v.empty()) CUDA_CHECK(cudaMemcpy(buffer.get(), v.data(), v.size() * sizeof(T), cudaMemcpyHostToDevice));
}
}  // namespace

template <class Real>
ObstacleView<Real> ObstacleMemory<Real>::upload(const ObstacleSet<Real>& set) {
    upload_vector(shapes, set.shapes);
    upload_vector(triangles, set.triangles);
    upload_vector(bin_start, set.bin_start);
    upload_vector(bin_triangles, set.bin_triangles);
    upload_vector(lookup_start, set.lookup_start);
    upload_vector(lookup_ids, set.lookup_ids);
    upload_vector(moving_start, set.moving_start);
    upload_vector(moving_obstacle, set.moving_obstacle);
    upload_vector(motions, set.motions);
    upload_vector(motion_path, set.motion_path);
    upload_vector(poses, set.poses);
    upload_vector(frames, set.frames);
    upload_vector(grids, set.grids);
    upload_vector(moving_points, set.moving_points);
    ObstacleView<Real> v = set.layout;
    v.shapes = shapes.get();
    v.triangles = triangles.get();
    v.bin_start = bin_start.get();
    v.bin_triangles = bin_triangles.get();
    v.lookup_start = lookup_start.get();
    v.lookup_ids = lookup_ids.get();
    v.moving_start = moving_start.get();
    v.moving_obstacle = moving_obstacle.get();
    v.motions = motions.get();
    v.motion_path = motion_path.get();
    v.poses = poses.get();
    v.frames = frames.get();
    v.grids = grids.get();
    v.moving_points = moving_points.get();
    return v;
}

template struct ObstacleMemory<float>;
template struct ObstacleMemory<double>;
template struct BoundaryMemory<float>;
template struct BoundaryMemory<double>;

}  // namespace sphcore::gpu
