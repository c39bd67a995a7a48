// The backend interface the bindings see: one abstract solver, one factory per backend.
// Arrays cross it in particle-id order (the order the particles were given), whatever order
// the backend keeps them in internally.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

#include "effects.hpp"
#include "params.hpp"

namespace sphcore {

enum class Precision { Float32, Float64 };

// DensityWarmStart, DivergenceWarmStart: DFSPH's solves' last pressures kappa, kappa_v (p / rho^2,
// id order), from which the next step's solves start (dfsph.hpp); only with DFSPH.
enum class Field { Positions, Velocities, Densities, Pressures, DensityWarmStart, DivergenceWarmStart };

// A run went non-finite: the first step at which a particle's density or pressure, velocity or
// position was NaN or infinite (the earliest step; at one step the lowest particle id; density or
// pressure before velocity before position). The bindings turn it into sphcore.SimulationError.
class NonFiniteError : public std::runtime_error {
public:
    NonFiniteError(std::int64_t step, std::uint32_t particle, const char* quantity, const std::string& detail)
        : std::runtime_error("the simulation went non-finite at step " + std::to_string(step) + ": particle " +
                             std::to_string(particle) + " has a non-finite " + quantity + " (" + detail + ")"),
          step(step), particle(particle), quantity(quantity) {}
    std::int64_t step;
    std::uint32_t particle;
    const char* quantity;
};

// A non-finite error's values of quantity q (kNonFiniteQuantities): the density and the pressure,
// or the three components of the velocity or the position.
inline std::string nonfinite_values(int q, const double (&v)[3]) {
    if (q == 0) return "density " + std::to_string(v[0]) + ", pressure " + std::to_string(v[1]);
    return std::to_string(v[0]) + ", " + std::to_string(v[1]) + ", " + std::to_string(v[2]);
}

// The pressure solve's work (DFSPH, dfsph.hpp): the last step's iterations and mean errors, and
// the iterations summed over the steps since the solver was made. All zero with WCSPH.
struct PressureSolveStats {
    int density_iterations = 0, divergence_iterations = 0;
    double density_error = 0.0, divergence_error = 0.0;
    std::int64_t density_iterations_total = 0, divergence_iterations_total = 0;
};

inline int field_components(Field f) { return (f == Field::Positions || f == Field::Velocities) ? 3 : 1; }

class Solver {
public:
    virtual ~Solver() = default;
    // Advance n steps of the scene's time step. Throws NonFiniteError when the state goes
    // non-finite (the CPU backend at once, the CUDA backend within scene.check_every steps).
    virtual void step(std::int64_t n) = 0;
    // Copy one field, n_particles() * field_components(f) values of the solver's precision.
    virtual void read(Field f, void* dst) const = 0;
    // Replace positions and velocities (n * 3 values each of the solver's precision, id order);
    // densities and pressures are recomputed for the new state.
    virtual void set_state(const void* positions, const void* velocities, std::size_t n) = 0;
    virtual std::size_t n_particles() const = 0;
    virtual Precision precision() const = 0;
    virtual std::string backend() const = 0;
    virtual double time() const = 0;
    virtual std::int64_t steps() const = 0;
    // Set the clock (a checkpoint's): steps taken and simulated time.
    virtual void set_clock(std::int64_t steps, double time) = 0;
    // Advance the simulated time by `duration`: with a fixed step, round(duration / dt) steps;
    // adaptive, as many steps as it takes, the last one shortened to land on the time exactly.
    virtual void advance(double duration) = 0;
    // The step last taken (or to be taken first) and the limit that set it (kStepLimiterNames).
    virtual double last_dt() const = 0;
    virtual int last_limiter() const = 0;
    // How a step runs on this backend for this scene (for benchmarks and tests: which kernels, and
    // their layout), in words.
    virtual std::string step_layout() const { return backend(); }
    // Memory the backend holds, by purpose ("state", "sort", "grid"), in bytes.
    virtual std::vector<std::pair<std::string, std::size_t>> memory() const = 0;

    virtual PressureSolveStats pressure_solve_stats() const = 0;
    // The force and torque (about the origin) the fluid exerted on each obstacle in the step last
    // taken, 6 numbers an obstacle (obstacle_loads.hpp); empty without obstacles.
    virtual std::vector<double> obstacle_loads() const = 0;

    // What a step carries over besides the state, so that a checkpoint resumes bit for bit: with
    // DFSPH the solves' warm starts (read as DensityWarmStart, DivergenceWarmStart; n values each of
    // the solver's precision, id order; set after set_state, which clears them), and the last force
    // pass's largest squared speed and acceleration, which set the next adaptive step.
    virtual void set_warm_start(const void* kappa, const void* kappa_v) = 0;
    virtual std::pair<double, double> step_maxima() const = 0;
    virtual void set_step_maxima(double v2max, double a2max) = 0;
    static constexpr const char* kNoDfsph = "the scene's pressure solver is not DFSPH: it has no warm start";

    // Foam (foam.hpp), in a scene with it; without, there are no diffuse particles and the setters throw.
    // The diffuse particles, kDiffuseValues values each of the solver's precision: x, y, z, lifetime,
    // vx, vy, vz, kind (DiffuseKind), in their order (survivors first, then the newest by parent id).
    virtual std::size_t n_diffuse() const { return 0; }
    virtual void read_diffuse(void* /*dst*/) const {}
    virtual void set_diffuse(const void* /*src*/, std::size_t /*n*/) { throw std::invalid_argument(kNoFoam); }
    // Each fluid particle's potentials of the last step (id order, kPotentialValues values each: trapped
    // air, wave crest, kinetic energy, neighbours), and the diffuse particles emitted and dropped (the
    // capacity full) since the solver was made.
    virtual void read_foam_potentials(void* /*dst*/) const { throw std::invalid_argument(kNoFoam); }
    virtual std::pair<std::uint64_t, std::uint64_t> foam_counts() const { return {0, 0}; }
    static constexpr int kDiffuseValues = 8, kPotentialValues = 4;
    // The positions (id order, float32 x, y, z) into an OpenGL buffer object of the calling thread's
    // current context, for the renderer: only a backend whose data already lives on that GPU can
    // (CUDA: the device copies into the buffer); the others throw, and the renderer uploads instead.
    // The backend may keep the buffer registered: release_gl_buffer must come before the buffer is
    // deleted (a no-op for a buffer it never wrote).
    virtual void write_positions_to_gl_buffer(unsigned /*gl_buffer*/) {
        throw std::invalid_argument("the " + backend() + " backend cannot write into an OpenGL buffer");
    }
    virtual void release_gl_buffer(unsigned /*gl_buffer*/) {}
    static constexpr const char* kNoFoam = "the scene has no foam (its effects do not list \"foam\")";
};

// A backend's solver in the scene's precision, Backend<float or double>; its passes pick their
// effects from the scene's mask (effects.hpp: with_effects).
template <template <class> class Backend>
std::unique_ptr<Solver> make_for_precision(const SceneConfig& scene, Precision precision, const void* positions,
                                           const void* velocities, std::size_t n) {
    if ((scene.effects & ~(kAllEffects | kPassEffects)) != 0)
        throw std::invalid_argument("unknown effects in the scene's mask: " + std::to_string(scene.effects));
    if (precision == Precision::Float32)
        return std::make_unique<Backend<float>>(scene, static_cast<const float*>(positions),
                                                static_cast<const float*>(velocities), n);
    return std::make_unique<Backend<double>>(scene, static_cast<const double*>(positions),
                                             static_cast<const double*>(velocities), n);
}

// CPU backend (always built). positions/velocities: n * 3 values of the given precision.
std::unique_ptr<Solver> make_cpu_solver(const SceneConfig& scene, Precision precision, const void* positions,
                                        const void* velocities, std::size_t n);

// CUDA backend. Where CUDA was not compiled it throws std::runtime_error saying so.
std::unique_ptr<Solver> make_cuda_solver(const SceneConfig& scene, Precision precision, const void* positions,
                                         const void* velocities, std::size_t n);

// Whether the CUDA backend can run here; if not, `why` says so (not compiled, no driver, no device).
bool cuda_usable(std::string& why);
// A description of the CUDA build ("compiled for sm_90 with nvcc 13.0", or why not compiled).
std::string cuda_build_description();
// Name of the CUDA device in use (empty if none).
std::string cuda_device_name();

}  // namespace sphcore
