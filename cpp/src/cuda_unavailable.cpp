// Linked in place of cuda/ when the build found no CUDA compiler.
#include <stdexcept>

#include "sphcore/solver.hpp"

namespace sphcore {

std::unique_ptr<Solver> make_cuda_solver(const SceneConfig&, Precision, const void*, const void*, std::size_t) {
    throw std::runtime_error("the CUDA backend is not available: " + cuda_build_description());
}

bool cuda_usable(std::string& why) {
    why = cuda_build_description();
    return false;
}

std::string cuda_build_description() { return "not compiled (" SPHCORE_CUDA_REASON ")"; }

std::string cuda_device_name() { return ""; }

}  // namespace sphcore
