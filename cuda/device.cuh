// The CUDA backend's device plumbing, shared by every stage: error checks, owned streams and
// device buffers, the solver's vector types and device clock, the launch geometry, and the
// launches themselves (cudaLaunchKernelEx, with programmatic dependent launch where the step
// allows it: wait_for_previous_kernel).
//
// Linkage: the types here and in the other stage headers that cross translation units (buffers,
// plain structs of device pointers) are in namespace sphcore::gpu; device functions and
// device-only types are in an anonymous namespace inside it, as they were in the single
// translation unit the backend grew from, so that each .cu compiles them exactly as before
// (internal linkage: the same inlining, the same machine code; bench/compare_sass.sh checks it).
// CUDA_SEPARABLE_COMPILATION is off: a kernel is launched from the translation unit that defines
// it, through the host-side launchers that each stage's header declares.
#pragma once

#include <cuda_runtime.h>

#include <cstddef>
#include <sstream>
#include <stdexcept>
#include <string>

#include "sphcore/grid.hpp"

namespace sphcore::gpu {

inline void check_cuda(cudaError_t e, const char* what) {
    if (e != cudaSuccess) {
        cudaGetLastError();  // clear a sticky-free error so later calls are not poisoned
        throw std::runtime_error(std::string("CUDA error in ") + what + ": " + cudaGetErrorName(e) + " (" +
                                 cudaGetErrorString(e) + ")");
    }
}
#define CUDA_CHECK(call) ::sphcore::gpu::check_cuda((call), #call)

// A non-blocking stream, destroyed with its owner (also where the owner's constructor throws).
class Stream {
public:
    Stream() = default;
    ~Stream() { if (handle_) cudaStreamDestroy(handle_); }
    Stream(const Stream&) = delete;
    Stream& operator=(const Stream&) = delete;
    void create() { CUDA_CHECK(cudaStreamCreateWithFlags(&handle_, cudaStreamNonBlocking)); }
    operator cudaStream_t() const { return handle_; }

private:
    cudaStream_t handle_ = nullptr;
};

// A device buffer; allocation failure says how much was asked and how much is free.
template <class T>
class DeviceBuffer {
public:
    DeviceBuffer() = default;
    explicit DeviceBuffer(std::size_t count) { allocate(count); }
    ~DeviceBuffer() { if (ptr_) cudaFree(ptr_); }
    DeviceBuffer(const DeviceBuffer&) = delete;
    DeviceBuffer& operator=(const DeviceBuffer&) = delete;
    void allocate(std::size_t count) {
        if (ptr_) { cudaFree(ptr_); ptr_ = nullptr; }
        count_ = count;
        if (count == 0) return;
        const std::size_t bytes = count * sizeof(T);
        const cudaError_t e = cudaMalloc(&ptr_, bytes);
        if (e != cudaSuccess) {
            cudaGetLastError();
            ptr_ = nullptr;
            std::size_t free_b = 0, total_b = 0;
            cudaMemGetInfo(&free_b, &total_b);
            std::ostringstream msg;
            msg << "CUDA out of memory: asked for " << bytes << " bytes (" << double(bytes) / (1 << 20) << " MiB), "
                << double(free_b) / (1 << 20) << " MiB free of " << double(total_b) / (1 << 20) << " MiB ("
                << cudaGetErrorString(e) << ")";
            throw std::runtime_error(msg.str());
        }
    }
    T* get() const { return ptr_; }
    std::size_t size() const { return count_; }
    std::size_t bytes() const { return count_ * sizeof(T); }

private:
    T* ptr_ = nullptr;
    std::size_t count_ = 0;
};

// One T in pinned host memory that kernels can write (mapped; the same address on both sides).
template <class T>
class PinnedHostValue {
public:
    PinnedHostValue() = default;
    ~PinnedHostValue() { if (ptr_) cudaFreeHost(ptr_); }
    void allocate() {
        if (!ptr_) CUDA_CHECK(cudaHostAlloc(reinterpret_cast<void**>(&ptr_), sizeof(T), cudaHostAllocMapped));
        *ptr_ = T{};
    }
    PinnedHostValue(const PinnedHostValue&) = delete;
    PinnedHostValue& operator=(const PinnedHostValue&) = delete;
    T* get() const { return ptr_; }

private:
    T* ptr_ = nullptr;
};

// 3- and 4-vectors of the solver's precision; the 4-vectors are aligned for one wide load.
template <class Real>
struct Real3 {
    Real x, y, z;
};
template <class Real>
struct alignas(4 * sizeof(Real)) Real4 {
    Real x, y, z, w;
};

// Threads a block (every kernel but the one-kernel sort's), and a warp's.
constexpr int kBlock = 128;
constexpr unsigned kWarp = 32;
inline unsigned blocks_for(std::size_t n) { return unsigned((n + kBlock - 1) / kBlock); }
static_assert(32 % kSumLanes == 0 && kBlock % 32 == 0, "a particle's sum lanes must lie in one warp");

// The clock on the device: steps taken, simulated time (adaptive mode), the last step's dt and
// limiter, and the largest squared speed and acceleration of the last force pass, which set the
// next adaptive dt.
template <class Real>
struct DeviceClock {
    unsigned long long steps;
    double time;
    double t_end;  // advance(): the time to land on; 0 when not advancing
    Real dt;
    int limiter;
    Real v2max, a2max;
    Real step_dt;  // what this step's force pass integrates with: dt, or 0 in a step past t_end
    // a fixed step's clock: time = base_time + (steps - base_steps) fixed_dt (the host's, which
    // set_clock sets), for the moving obstacles' poses
    double base_time;
    unsigned long long base_steps;
    double fixed_dt;
};

namespace {

// Programmatic dependent launch (Hopper; launch with programmatic = true below): a kernel launched
// that way may start while the one before it drains, and waits here before it reads anything that
// one wrote. It then lets the next kernel's blocks come in, to wait at the same point: the next
// kernel is launched once every block of this one has passed here, so its early blocks take only
// the slots that this one's last blocks free as they finish, and its launch and ramp-up overlap
// this one's drain. Since a kernel lets the next in only after its own wait, what a kernel does
// before its wait may read what the kernels before its predecessor wrote. (A kernel launched
// plainly, as where the pressure solver's conditional nodes need plain dependencies, has waited
// for its predecessor already, and lets in no kernel early.)
__device__ inline void wait_for_previous_kernel() {
#if defined(__CUDA_ARCH__) && __CUDA_ARCH__ >= 900
    cudaGridDependencySynchronize();
    cudaTriggerProgrammaticLaunchCompletion();
#endif
}

// Launches kernel<<<blocks, threads>>> on the stream; programmatic: with programmatic dependent
// launch (the kernel calls wait_for_previous_kernel before it reads its predecessor's results).
template <class... Params, class... Args>
void launch(cudaStream_t stream, bool programmatic, void (*kernel)(Params...), dim3 blocks, dim3 threads, Args... args) {
    cudaLaunchConfig_t config = {};
    config.gridDim = blocks;
    config.blockDim = threads;
    config.stream = stream;
    cudaLaunchAttribute attribute = {};
    attribute.id = cudaLaunchAttributeProgrammaticStreamSerialization;
    attribute.val.programmaticStreamSerializationAllowed = 1;
    config.attrs = programmatic ? &attribute : nullptr;
    config.numAttrs = programmatic ? 1 : 0;
    check_cuda(cudaLaunchKernelEx(&config, kernel, static_cast<Params>(args)...), "cudaLaunchKernelEx");
}
// The same with blocks of kBlock threads.
template <class... Params, class... Args>
void launch(cudaStream_t stream, bool programmatic, void (*kernel)(Params...), unsigned blocks, Args... args) {
    launch(stream, programmatic, kernel, dim3(blocks), dim3(kBlock), args...);
}

// How many blocks of `threads` threads of `kernel` a device of sm_count multiprocessors holds at once.
template <class... Params>
unsigned resident_blocks(void (*kernel)(Params...), unsigned threads, int sm_count) {
    int per_sm = 0;
    CUDA_CHECK(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&per_sm, kernel, int(threads), 0));
    return unsigned(per_sm) * unsigned(sm_count);
}

}  // namespace
}  // namespace sphcore::gpu
