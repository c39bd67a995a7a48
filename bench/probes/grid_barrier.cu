// What a kernel boundary and a grid-wide barrier cost on this device (bench/NOTES.md, log 28).
// Build and run: nvcc -O3 -arch=sm_90 -o /tmp/grid_barrier bench/probes/grid_barrier.cu && /tmp/grid_barrier
#include <cooperative_groups.h>
#include <cstdio>
#include <cstdlib>
#include <cuda_runtime.h>

#define CHECK(call)                                                                              \
    do {                                                                                         \
        cudaError_t e_ = (call);                                                                 \
        if (e_ != cudaSuccess) {                                                                 \
            std::fprintf(stderr, "%s:%d %s: %s\n", __FILE__, __LINE__, #call, cudaGetErrorString(e_)); \
            std::exit(1);                                                                        \
        }                                                                                        \
    } while (0)

__device__ unsigned g_arrived;

// The kernels of a PDL chain: wait for the previous kernel, then let the next one start.
__global__ void empty_chained() {
    asm volatile("griddepcontrol.wait;" ::: "memory");
    asm volatile("griddepcontrol.launch_dependents;");
}

// Each phase: a thread's store another block reads after the barrier (so the barrier must order it).
__device__ __forceinline__ void touch(unsigned* data, unsigned phase) {
    const unsigned i = blockIdx.x * blockDim.x + threadIdx.x, n = gridDim.x * blockDim.x;
    data[i] = phase + data[(i + 977 * blockDim.x) % n];
}

// One counter that only grows: barrier k is passed once it reaches k * blocks.
__device__ __forceinline__ void counter_barrier(unsigned target) {
    __syncthreads();
    if (threadIdx.x == 0) {
        asm volatile("red.release.gpu.global.add.u32 [%0], 1;" ::"l"(&g_arrived) : "memory");
        unsigned seen;
        do asm volatile("ld.acquire.gpu.global.u32 %0, [%1];" : "=r"(seen) : "l"(&g_arrived) : "memory");
        while (int(seen - target) < 0);
    }
    __syncthreads();
}

__global__ void counter_barriers(unsigned* data, int barriers, unsigned base) {
    for (int k = 1; k <= barriers; ++k) {
        touch(data, k);
        counter_barrier(base + unsigned(k) * gridDim.x);
    }
}

__global__ void cg_barriers(unsigned* data, int barriers) {
    auto grid = cooperative_groups::this_grid();
    for (int k = 1; k <= barriers; ++k) {
        touch(data, k);
        grid.sync();
    }
}

__global__ void touch_chained(unsigned* data, unsigned phase) {
    asm volatile("griddepcontrol.wait;" ::: "memory");
    asm volatile("griddepcontrol.launch_dependents;");
    touch(data, phase);
}

int main() {
    cudaDeviceProp prop;
    CHECK(cudaGetDeviceProperties(&prop, 0));
    std::printf("device: %s, %d SMs\n", prop.name, prop.multiProcessorCount);
    cudaStream_t s;
    CHECK(cudaStreamCreate(&s));
    cudaEvent_t a, b;
    CHECK(cudaEventCreate(&a));
    CHECK(cudaEventCreate(&b));
    unsigned* data;
    CHECK(cudaMalloc(&data, 1 << 24));
    CHECK(cudaMemset(data, 0, 1 << 24));
    const int threads = 256, kernels = 96, reps = 50;
    unsigned base = 0;
    for (int blocks : {32, 125, 132, 264}) {
        // A graph of `kernels` chained launches (programmatic dependent launch), as the solver's.
        float chain_ms[2];
        for (int with_work = 0; with_work < 2; ++with_work) {
            cudaGraph_t graph;
            CHECK(cudaStreamBeginCapture(s, cudaStreamCaptureModeGlobal));
            for (int k = 0; k < kernels; ++k) {
                cudaLaunchAttribute attr{};
                attr.id = cudaLaunchAttributeProgrammaticStreamSerialization;
                attr.val.programmaticStreamSerializationAllowed = 1;
                cudaLaunchConfig_t cfg{};
                cfg.gridDim = blocks;
                cfg.blockDim = threads;
                cfg.stream = s;
                cfg.attrs = &attr;
                cfg.numAttrs = 1;
                if (with_work) CHECK(cudaLaunchKernelEx(&cfg, touch_chained, data, unsigned(k)));
                else CHECK(cudaLaunchKernelEx(&cfg, empty_chained));
            }
            CHECK(cudaStreamEndCapture(s, &graph));
            cudaGraphExec_t exec;
            CHECK(cudaGraphInstantiate(&exec, graph, 0));
            CHECK(cudaGraphLaunch(exec, s));
            CHECK(cudaEventRecord(a, s));
            for (int r = 0; r < reps; ++r) CHECK(cudaGraphLaunch(exec, s));
            CHECK(cudaEventRecord(b, s));
            CHECK(cudaEventSynchronize(b));
            CHECK(cudaEventElapsedTime(&chain_ms[with_work], a, b));
            CHECK(cudaGraphExecDestroy(exec));
            CHECK(cudaGraphDestroy(graph));
        }
        // One launch with `kernels` barriers: the counter's and cooperative groups'.
        int fit = 0;
        CHECK(cudaOccupancyMaxActiveBlocksPerMultiprocessor(&fit, counter_barriers, threads, 0));
        if (blocks > fit * prop.multiProcessorCount) continue;
        counter_barriers<<<blocks, threads, 0, s>>>(data, kernels, base);
        CHECK(cudaGetLastError());
        base += unsigned(kernels * blocks);
        CHECK(cudaEventRecord(a, s));
        for (int r = 0; r < reps; ++r) {
            counter_barriers<<<blocks, threads, 0, s>>>(data, kernels, base);
            CHECK(cudaGetLastError());
            base += unsigned(kernels * blocks);
        }
        CHECK(cudaEventRecord(b, s));
        CHECK(cudaEventSynchronize(b));
        float counter_ms;
        CHECK(cudaEventElapsedTime(&counter_ms, a, b));
        int barriers = kernels;
        void* args[] = {&data, &barriers};
        CHECK(cudaLaunchCooperativeKernel((void*)cg_barriers, blocks, threads, args, 0, s));
        CHECK(cudaEventRecord(a, s));
        for (int r = 0; r < reps; ++r) CHECK(cudaLaunchCooperativeKernel((void*)cg_barriers, blocks, threads, args, 0, s));
        CHECK(cudaEventRecord(b, s));
        CHECK(cudaEventSynchronize(b));
        float cg_ms;
        CHECK(cudaEventElapsedTime(&cg_ms, a, b));
        const double per = 1e3 / (reps * kernels);  // ms over all -> us each
        std::printf("blocks %4d x %d: chained empty kernel %.2f us, chained touching kernel %.2f us, "
                    "counter barrier %.2f us, cg grid.sync %.2f us\n",
                    blocks, threads, chain_ms[0] * per, chain_ms[1] * per, counter_ms * per, cg_ms * per);
    }
    CHECK(cudaDeviceSynchronize());
    return 0;
}
