// The fluid stage's kernels in float (fluid_kernels.cuh): density, normals and forces for every
// layout and effects mask, and their launches. (The double ones are fluid_double.cu's: the build
// compiles the two at once.)
#include "fluid_kernels.cuh"

namespace sphcore::gpu {

template void enqueue_density<float>(const StepView<float>&, bool);
template void enqueue_moving_obstacle_poses<float>(const StepView<float>&);
template void enqueue_normals<float>(const StepView<float>&);
template void enqueue_forces<float>(const StepView<float>&);

}  // namespace sphcore::gpu
