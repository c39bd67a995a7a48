// The fluid stage's kernels in double (fluid_kernels.cuh): density, normals and forces for every
// layout and effects mask, and their launches. (The float ones are fluid_float.cu's: the build
// compiles the two at once.)
#include "fluid_kernels.cuh"

namespace sphcore::gpu {

template void enqueue_density<double>(const StepView<double>&, bool);
template void enqueue_moving_obstacle_poses<double>(const StepView<double>&);
template void enqueue_normals<double>(const StepView<double>&);
template void enqueue_forces<double>(const StepView<double>&);

}  // namespace sphcore::gpu
