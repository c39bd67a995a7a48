// pybind11 bindings of the module sphcore._core. Knows the backends only through solver.hpp.
#include <omp.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <array>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "sphcore/boundary.hpp"
#include "sphcore/effects.hpp"
#include "sphcore/grid.hpp"
#include "sphcore/motion.hpp"
#include "sphcore/obstacle_set.hpp"
#include "sphcore/probe.hpp"
#include "sphcore/solver.hpp"
#include "sphcore/stages.hpp"

namespace py = pybind11;
using namespace sphcore;

#ifndef SPHCORE_VERSION
#define SPHCORE_VERSION "0.0.0"
#endif

namespace {

std::array<double, 3> get3(const double (&a)[3]) { return {a[0], a[1], a[2]}; }
void set3(double (&a)[3], const std::array<double, 3>& v) {
    for (int i = 0; i < 3; ++i) a[i] = v[i];
}

template <class Real>
py::array read_field(const Solver& s, Field f) {
    const int c = field_components(f);
    const auto n = py::ssize_t(s.n_particles());
    py::array_t<Real> out = c == 3 ? py::array_t<Real>({n, py::ssize_t(3)}) : py::array_t<Real>({n});
    {
        py::gil_scoped_release nogil;
        s.read(f, out.mutable_data());
    }
    return out;
}

// Positions and velocities arrive from Python already validated and converted to contiguous
// (n, 3) arrays of the solver's dtype.
template <class Real>
std::pair<const void*, const void*> state_pointers(const py::array& x, const py::array& v) {
    if (!py::isinstance<py::array_t<Real>>(x) || !py::isinstance<py::array_t<Real>>(v))
        throw py::type_error("positions and velocities must have the solver's dtype");
    if (x.ndim() != 2 || x.shape(1) != 3 || v.ndim() != 2 || v.shape(1) != 3 || x.shape(0) != v.shape(0))
        throw py::value_error("positions and velocities must both have shape (n, 3)");
    if (!(x.flags() & py::array::c_style) || !(v.flags() & py::array::c_style))
        throw py::value_error("positions and velocities must be C-contiguous");
    return {x.data(), v.data()};
}

std::unique_ptr<Solver> make_solver(const SceneConfig& cfg, const std::string& backend, const std::string& precision,
                                    const py::array& x, const py::array& v) {
    const Precision prec = precision == "float64" ? Precision::Float64 : Precision::Float32;
    auto [xp, vp] = prec == Precision::Float64 ? state_pointers<double>(x, v) : state_pointers<float>(x, v);
    const auto n = std::size_t(x.shape(0));
    py::gil_scoped_release nogil;
    if (backend == "cpu") return make_cpu_solver(cfg, prec, xp, vp, n);
    if (backend == "cuda") return make_cuda_solver(cfg, prec, xp, vp, n);
    throw std::invalid_argument("unknown backend '" + backend + "'");
}

template <class Real>
py::array read_foam(const Solver& s, bool potentials) {
    const auto rows = py::ssize_t(potentials ? s.n_particles() : s.n_diffuse());
    const auto cols = py::ssize_t(potentials ? Solver::kPotentialValues : Solver::kDiffuseValues);
    py::array_t<Real> out({rows, cols});
    py::gil_scoped_release nogil;
    if (potentials) s.read_foam_potentials(out.mutable_data());
    else s.read_diffuse(out.mutable_data());
    return out;
}

// A body's prescribed motion (motion.hpp): the Motion the scene's [obstacle.motion] table becomes
// (python/sphcore/motion.py), its kinds, and its pose and trigonometry evaluated as the backends do.
void bind_motion(py::module_& m) {
    py::class_<Motion> motion(m, "Motion");
    motion.def(py::init<>())
        .def_readwrite("kind", &Motion::kind)
        .def_property("axis", [](const Motion& o) { return get3(o.axis); },
                      [](Motion& o, const std::array<double, 3>& v) { set3(o.axis, v); })
        .def_property("pivot", [](const Motion& o) { return get3(o.pivot); },
                      [](Motion& o, const std::array<double, 3>& v) { set3(o.pivot, v); });
    for (auto [name, member] : {std::pair{"amplitude", &Motion::amplitude}, {"period", &Motion::period},
                                {"phase", &Motion::phase}, {"rate", &Motion::rate}, {"start", &Motion::start},
                                {"ramp", &Motion::ramp}, {"speed", &Motion::speed}, {"distance", &Motion::distance}})
        motion.def_readwrite(name, member);
    motion.def_readwrite("path_first", &Motion::path_first).def_readwrite("path_rows", &Motion::path_rows);
    m.attr("MOTION_NONE") = kMotionNone;
    m.attr("MOTION_SINUSOID") = kMotionSinusoid;
    m.attr("MOTION_ROTATION") = kMotionRotation;
    m.attr("MOTION_PATH") = kMotionPath;
    m.attr("MOTION_LIFT") = kMotionLift;
    m.attr("PATH_COLUMNS") = kPathColumns;

    using Doubles = py::array_t<double, py::array::c_style | py::array::forcecast>;
    m.def("body_pose", [](const Motion& motion, const Doubles& path, const Doubles& t) {
        if (path.ndim() != 2 || path.shape(1) != kPathColumns)
            throw py::value_error("path must have shape (rows, " + std::to_string(kPathColumns) + ")");
        if (motion.kind == kMotionPath && (motion.path_first < 0 || motion.path_rows < 2 ||
                                           motion.path_first + motion.path_rows > path.shape(0)))
            throw py::value_error("the motion's path rows " + std::to_string(motion.path_first) + " + " +
                                  std::to_string(motion.path_rows) + " do not lie in the path's " +
                                  std::to_string(path.shape(0)) + " rows (a path needs at least 2)");
        const auto n = py::ssize_t(t.size());
        std::vector<BodyPose> poses(static_cast<std::size_t>(n));
        probe_body_pose(motion, path.data(), t.data(), std::size_t(n), poses.data());
        std::vector<py::ssize_t> lead(t.shape(), t.shape() + t.ndim());
        auto shaped = [&](std::initializer_list<py::ssize_t> tail) {
            std::vector<py::ssize_t> s = lead;
            s.insert(s.end(), tail);
            return py::array_t<double>(s);
        };
        py::array_t<double> r = shaped({3, 3}), d = shaped({3}), v = shaped({3}), w = shaped({3});
        double *pr = r.mutable_data(), *pd = d.mutable_data(), *pv = v.mutable_data(), *pw = w.mutable_data();
        for (py::ssize_t k = 0; k < n; ++k) {
            const BodyPose& p = poses[std::size_t(k)];
            for (int i = 0; i < 3; ++i) {
                for (int j = 0; j < 3; ++j) pr[9 * k + 3 * i + j] = p.rotation[i][j];
                pd[3 * k + i] = p.translation[i];
                pv[3 * k + i] = p.velocity[i];
                pw[3 * k + i] = p.omega[i];
            }
        }
        return py::make_tuple(r, d, v, w);
    }, py::arg("motion"), py::arg("path"), py::arg("t"),
       "the pose at each time t (motion.hpp: body_pose) as (R, d, v, omega): arrays of shape t.shape + (3, 3) and "
       "t.shape + (3,); path: the keyframe table (rows, PATH_COLUMNS) a path's rows index");
    m.def("probe_sin_cos_deg", [](const Doubles& degrees) {
        py::array_t<double> s(std::vector<py::ssize_t>(degrees.shape(), degrees.shape() + degrees.ndim()));
        py::array_t<double> c(std::vector<py::ssize_t>(degrees.shape(), degrees.shape() + degrees.ndim()));
        probe_sin_cos_deg(degrees.data(), std::size_t(degrees.size()), s.mutable_data(), c.mutable_data());
        return py::make_tuple(s, c);
    }, py::arg("degrees"), "sin and cos of angles in degrees as the backends compute them (motion.hpp: sin_cos_deg)");
}

}  // namespace

PYBIND11_MODULE(_core, m) {
    m.doc() = "sphcore's compiled core: SPH solvers (CPU, CUDA)";
    py::register_exception<NonFiniteError>(m, "NonFiniteError", PyExc_RuntimeError);

    py::class_<ObstacleShape>(m, "ObstacleShape")
        .def(py::init<>())
        .def_readwrite("kind", &ObstacleShape::kind)
        .def_property("a", [](const ObstacleShape& o) { return get3(o.a); },
                      [](ObstacleShape& o, const std::array<double, 3>& v) { set3(o.a, v); })
        .def_property("b", [](const ObstacleShape& o) { return get3(o.b); },
                      [](ObstacleShape& o, const std::array<double, 3>& v) { set3(o.b, v); })
        .def_property("triangles", [](const ObstacleShape& o) {
            py::array_t<double> out(py::ssize_t(o.triangles.size()));
            std::copy(o.triangles.begin(), o.triangles.end(), out.mutable_data());
            return out;
        }, [](ObstacleShape& o, py::array_t<double, py::array::c_style | py::array::forcecast> t) {
            o.triangles.assign(t.data(), t.data() + t.size());
        }, "a mesh's triangles: 9 numbers each (three vertices, counter-clockwise seen from outside)")
        .def_readwrite("motion", &ObstacleShape::motion, "its prescribed motion (kind MOTION_NONE: static)");
    py::list pressure_solvers;
    for (const PressureSolverInfo& s : kPressureSolvers) pressure_solvers.append(s.name);
    m.attr("PRESSURE_SOLVERS") = pressure_solvers;  // the scene's pressure_solver values (pressure_solver.hpp)
    m.attr("OBSTACLE_BOX") = int(kObstacleBox);
    m.attr("OBSTACLE_SPHERE") = int(kObstacleSphere);
    m.attr("OBSTACLE_MESH") = int(kObstacleMesh);

    using Pair = std::array<double, 2>;
    auto pair = [](double (FoamConfig::*field)[2]) {
        return std::make_pair([field](const FoamConfig& f) { return Pair{(f.*field)[0], (f.*field)[1]}; },
                              [field](FoamConfig& f, const Pair& v) { (f.*field)[0] = v[0]; (f.*field)[1] = v[1]; });
    };
    py::class_<FoamConfig> foam(m, "FoamConfig");
    foam.def(py::init<>());
    for (auto [name, field] : {std::make_pair("trapped_air", &FoamConfig::trapped_air),
                               std::make_pair("wave_crest", &FoamConfig::wave_crest),
                               std::make_pair("speed", &FoamConfig::speed),
                               std::make_pair("lifetime", &FoamConfig::lifetime)}) {
        auto [get, set] = pair(field);
        foam.def_property(name, get, set);
    }
    foam.def_readwrite("trapped_air_rate", &FoamConfig::trapped_air_rate)
        .def_readwrite("wave_crest_rate", &FoamConfig::wave_crest_rate)
        .def_readwrite("buoyancy", &FoamConfig::buoyancy)
        .def_readwrite("drag", &FoamConfig::drag)
        .def_readwrite("surface_normal_min", &FoamConfig::surface_normal_min)
        .def_readwrite("spray_below", &FoamConfig::spray_below)
        .def_readwrite("bubble_above", &FoamConfig::bubble_above)
        .def_readwrite("capacity", &FoamConfig::capacity);

    py::class_<SceneConfig>(m, "SceneConfig")
        .def(py::init<>())
        .def_readwrite("rest_density", &SceneConfig::rest_density)
        .def_readwrite("gas_constant", &SceneConfig::gas_constant)
        .def_readwrite("tait_sound_speed", &SceneConfig::tait_sound_speed)
        .def_readwrite("viscosity", &SceneConfig::viscosity)
        .def_readwrite("particle_mass", &SceneConfig::particle_mass)
        .def_readwrite("smoothing_radius", &SceneConfig::smoothing_radius)
        .def_readwrite("time_step", &SceneConfig::time_step)
        .def_readwrite("wall_damping", &SceneConfig::wall_damping)
        .def_readwrite("walls", &SceneConfig::walls)
        .def_readwrite("analytic_walls", &SceneConfig::analytic_walls)
        .def_readwrite("clamp_negative_pressure", &SceneConfig::clamp_negative_pressure)
        .def_readwrite("artificial_viscosity", &SceneConfig::artificial_viscosity)
        .def_readwrite("xsph", &SceneConfig::xsph)
        .def_readwrite("surface_tension", &SceneConfig::surface_tension)
        .def_readwrite("effects", &SceneConfig::effects)
        .def_readwrite("obstacles", &SceneConfig::obstacles)
        .def_readwrite("foam", &SceneConfig::foam)
        .def_property("boundary_particles",
                      [](const SceneConfig& c) {
                          py::array_t<double> out({py::ssize_t(c.boundary_particles.size() / 3), py::ssize_t(3)});
                          std::copy(c.boundary_particles.begin(), c.boundary_particles.end(), out.mutable_data());
                          return out;
                      },
                      [](SceneConfig& c, py::array_t<double, py::array::c_style | py::array::forcecast> x) {
                          if (x.size() > 0 && (x.ndim() != 2 || x.shape(1) != 3))
                              throw py::value_error("boundary_particles must have shape (n, 3)");
                          c.boundary_particles.assign(x.data(), x.data() + x.size());
                      })
        .def_property("boundary_obstacle",
                      [](const SceneConfig& c) {
                          py::array_t<int> out(py::ssize_t(c.boundary_obstacle.size()));
                          std::copy(c.boundary_obstacle.begin(), c.boundary_obstacle.end(), out.mutable_data());
                          return out;
                      },
                      [](SceneConfig& c, py::array_t<int, py::array::c_style | py::array::forcecast> o) {
                          c.boundary_obstacle.assign(o.data(), o.data() + o.size());
                      }, "the obstacle each boundary particle samples (-1: the walls')")
        .def_property("motion_path",
                      [](const SceneConfig& c) {
                          py::array_t<double> out({py::ssize_t(c.motion_path.size() / kPathColumns), py::ssize_t(kPathColumns)});
                          std::copy(c.motion_path.begin(), c.motion_path.end(), out.mutable_data());
                          return out;
                      },
                      [](SceneConfig& c, py::array_t<double, py::array::c_style | py::array::forcecast> x) {
                          if (x.size() > 0 && (x.ndim() != 2 || x.shape(1) != kPathColumns))
                              throw py::value_error("motion_path must have shape (rows, " + std::to_string(kPathColumns) + ")");
                          c.motion_path.assign(x.data(), x.data() + x.size());
                      }, "the moving obstacles' path keyframes (t, x, y, z, angles about x, y, z)")
        .def_readwrite("check_every", &SceneConfig::check_every)
        .def_readwrite("adaptive", &SceneConfig::adaptive)
        .def_readwrite("cfl_factor", &SceneConfig::cfl_factor)
        .def_readwrite("viscous_factor", &SceneConfig::viscous_factor)
        .def_readwrite("force_factor", &SceneConfig::force_factor)
        .def_property(
            "pressure_solver", [](const SceneConfig& c) { return std::string(pressure_solver_info(c.pressure_solver).name); },
            [](SceneConfig& c, const std::string& name) { c.pressure_solver = pressure_solver_of(name); })
        .def_readwrite("dfsph_density_tolerance", &SceneConfig::dfsph_density_tolerance)
        .def_readwrite("dfsph_divergence_tolerance", &SceneConfig::dfsph_divergence_tolerance)
        .def_readwrite("dfsph_max_iterations", &SceneConfig::dfsph_max_iterations)
        .def_readwrite("dfsph_divergence_free", &SceneConfig::dfsph_divergence_free)
        .def_readwrite("dfsph_recompression", &SceneConfig::dfsph_recompression)
        .def_property("gravity", [](const SceneConfig& c) { return get3(c.gravity); },
                      [](SceneConfig& c, const std::array<double, 3>& v) { set3(c.gravity, v); })
        .def_property("box_min", [](const SceneConfig& c) { return get3(c.box_min); },
                      [](SceneConfig& c, const std::array<double, 3>& v) { set3(c.box_min, v); })
        .def_property("box_max", [](const SceneConfig& c) { return get3(c.box_max); },
                      [](SceneConfig& c, const std::array<double, 3>& v) { set3(c.box_max, v); });

    py::class_<Solver>(m, "Solver")
        .def("step", [](Solver& s, std::int64_t n) {
            py::gil_scoped_release nogil;
            s.step(n);
        })
        .def("read", [](const Solver& s, const std::string& name) -> py::array {
            Field f;
            if (name == "positions") f = Field::Positions;
            else if (name == "velocities") f = Field::Velocities;
            else if (name == "densities") f = Field::Densities;
            else if (name == "pressures") f = Field::Pressures;
            else if (name == "density_warm_start") f = Field::DensityWarmStart;
            else if (name == "divergence_warm_start") f = Field::DivergenceWarmStart;
            else throw py::value_error("unknown field '" + name + "'");
            return s.precision() == Precision::Float64 ? read_field<double>(s, f) : read_field<float>(s, f);
        })
        .def("set_state", [](Solver& s, const py::array& x, const py::array& v) {
            auto [xp, vp] = s.precision() == Precision::Float64 ? state_pointers<double>(x, v)
                                                                 : state_pointers<float>(x, v);
            const auto n = std::size_t(x.shape(0));
            py::gil_scoped_release nogil;
            s.set_state(xp, vp, n);
        })
        .def("set_warm_start", [](Solver& s, const py::array& kappa, const py::array& kappa_v) {
            const bool f64 = s.precision() == Precision::Float64;
            for (const py::array* a : {&kappa, &kappa_v}) {
                if (f64 ? !py::isinstance<py::array_t<double>>(*a) : !py::isinstance<py::array_t<float>>(*a))
                    throw py::type_error("the warm starts must have the solver's dtype");
                if (a->ndim() != 1 || std::size_t(a->shape(0)) != s.n_particles() || !(a->flags() & py::array::c_style))
                    throw py::value_error("the warm starts must be contiguous arrays of n_particles values");
            }
            s.set_warm_start(kappa.data(), kappa_v.data());
        })
        .def_property_readonly("step_maxima", &Solver::step_maxima)
        .def("set_step_maxima", &Solver::set_step_maxima, py::arg("v2max"), py::arg("a2max"))
        .def_property_readonly("n_particles", &Solver::n_particles)
        .def_property_readonly("backend", &Solver::backend)
        .def_property_readonly("step_layout", &Solver::step_layout)
        .def_property_readonly("precision", [](const Solver& s) {
            return s.precision() == Precision::Float64 ? "float64" : "float32";
        })
        .def_property_readonly("time", &Solver::time)
        .def_property_readonly("steps", &Solver::steps)
        .def("set_clock", &Solver::set_clock, py::arg("steps"), py::arg("time"))
        .def("advance", [](Solver& s, double duration) {
            py::gil_scoped_release nogil;
            s.advance(duration);
        })
        .def_property_readonly("last_dt", &Solver::last_dt)
        .def_property_readonly("last_limiter", [](const Solver& s) { return kStepLimiterNames[s.last_limiter()]; })
        .def_property_readonly("n_diffuse", &Solver::n_diffuse)
        .def("write_positions_to_gl_buffer", &Solver::write_positions_to_gl_buffer, py::arg("gl_buffer"))
        .def("release_gl_buffer", &Solver::release_gl_buffer, py::arg("gl_buffer"))
        .def("read_diffuse", [](const Solver& s) {
            return s.precision() == Precision::Float64 ? read_foam<double>(s, false) : read_foam<float>(s, false);
        }, "the diffuse particles, (n, 8): x, y, z, lifetime, vx, vy, vz, kind (0 spray, 1 foam, 2 bubble)")
        .def("read_foam_potentials", [](const Solver& s) {
            return s.precision() == Precision::Float64 ? read_foam<double>(s, true) : read_foam<float>(s, true);
        }, "each fluid particle's last potentials, (n, 4): trapped air, wave crest, kinetic energy, neighbours")
        .def("set_diffuse", [](Solver& s, const py::array& d) {
            const bool f64 = s.precision() == Precision::Float64;
            if (!(f64 ? py::isinstance<py::array_t<double>>(d) : py::isinstance<py::array_t<float>>(d)))
                throw py::type_error("diffuse particles must have the solver's dtype");
            if (d.ndim() != 2 || d.shape(1) != Solver::kDiffuseValues || !(d.flags() & py::array::c_style))
                throw py::value_error("diffuse particles must be a C-contiguous array of shape (n, 8)");
            const auto n = std::size_t(d.shape(0));
            py::gil_scoped_release nogil;
            s.set_diffuse(d.data(), n);
        })
        .def_property_readonly("foam_counts", &Solver::foam_counts, "diffuse particles emitted, and dropped (capacity full)")
        .def_property_readonly("pressure_solve_stats", [](const Solver& s) {
            const PressureSolveStats t = s.pressure_solve_stats();
            py::dict d;
            d["density_iterations"] = t.density_iterations;
            d["density_error"] = t.density_error;
            d["divergence_iterations"] = t.divergence_iterations;
            d["divergence_error"] = t.divergence_error;
            d["density_iterations_total"] = t.density_iterations_total;
            d["divergence_iterations_total"] = t.divergence_iterations_total;
            return d;
        }, "DFSPH's last step: iterations and mean errors of its solves, and the iterations summed over all steps")
        .def("obstacle_loads", [](const Solver& s) {
            std::vector<double> loads;
            {
                py::gil_scoped_release nogil;
                loads = s.obstacle_loads();
            }
            py::array_t<double> out({py::ssize_t(loads.size() / 6), py::ssize_t(6)});
            std::copy(loads.begin(), loads.end(), out.mutable_data());
            return out;
        }, "the force [N] and torque about the origin [N m] the fluid exerted on each obstacle in the last step, (obstacles, 6)")
        .def("memory", [](const Solver& s) {
            py::dict d;
            for (const auto& [k, v] : s.memory()) d[py::str(k)] = v;
            return d;
        }, "bytes held by the backend, by purpose (state, sort, grid)");

    m.def("make_solver", &make_solver, py::arg("config"), py::arg("backend"), py::arg("precision"),
          py::arg("positions"), py::arg("velocities"));

    m.def("probe_boundary", [](const SceneConfig& cfg, const std::string& precision) {
        auto probe = [&](auto real) {
            using Real = decltype(real);
            const BoundaryParticles<Real> b = make_boundary<Real>(cfg, make_params<Real>(cfg));
            py::array_t<double> x({py::ssize_t(b.size()), py::ssize_t(3)}), psi(py::ssize_t(b.size()));
            for (std::size_t k = 0; k < b.size(); ++k) {
                x.mutable_at(k, 0) = b.x[k]; x.mutable_at(k, 1) = b.y[k]; x.mutable_at(k, 2) = b.z[k];
                psi.mutable_at(k) = double(b.psi_over_m[k]) * cfg.particle_mass;
            }
            return py::make_tuple(x, psi);
        };
        return precision == "float64" ? probe(double{}) : probe(float{});
    }, "the obstacles' boundary particles as the backends keep them: positions (sorted by column) and Psi_b");
    m.def("probe_kernels", [](const SceneConfig& cfg, py::array_t<double, py::array::c_style | py::array::forcecast> r,
                              const std::string& precision) {
        const auto n = py::ssize_t(r.size());
        py::array_t<double> w(n), g(n), l(n), c(n);
        (precision == "float64" ? probe_kernels<double> : probe_kernels<float>)(
            cfg, r.data(), std::size_t(n), w.mutable_data(), g.mutable_data(), l.mutable_data(), c.mutable_data());
        return py::make_tuple(w, g, l, c);
    }, "W_poly6(r), grad W_spiky / r_vec, lap W_viscosity and C(r) / r (Akinci's cohesion) at each r, "
       "as the core computes them");
    m.def("probe_grid_pairs", [](const SceneConfig& cfg, py::array_t<double, py::array::c_style | py::array::forcecast> x,
                                 const std::string& precision, bool pruned) {
        if (x.ndim() != 2 || x.shape(1) != 3) throw py::value_error("positions must have shape (n, 3)");
        auto pairs = (precision == "float64" ? probe_grid_pairs<double> : probe_grid_pairs<float>)(
            cfg, x.data(), std::size_t(x.shape(0)), pruned);
        py::array_t<std::uint32_t> out({py::ssize_t(pairs.size() / 2), py::ssize_t(2)});
        std::copy(pairs.begin(), pairs.end(), out.mutable_data());
        return out;
    }, py::arg("config"), py::arg("positions"), py::arg("precision"), py::arg("pruned") = false,
       "pairs (i < j) closer than h, found through the neighbour grid (pruned: the CUDA kernels' pruned rows)");
    m.def("probe_keep_out", [](const SceneConfig& cfg, py::array_t<double, py::array::c_style | py::array::forcecast> start,
                               py::array_t<double, py::array::c_style | py::array::forcecast> end,
                               py::array_t<double, py::array::c_style | py::array::forcecast> velocity,
                               const std::string& precision) {
        for (const auto* a : {&start, &end, &velocity})
            if (a->ndim() != 2 || a->shape(1) != 3 || a->shape(0) != start.shape(0))
                throw py::value_error("start, end and velocity must have the same shape (n, 3)");
        const auto n = start.shape(0);
        py::array_t<double> x_out({n, py::ssize_t(3)}), v_out({n, py::ssize_t(3)});
        auto probe = [&](auto real) {
            using Real = decltype(real);
            SimParams<Real> p = make_params<Real>(cfg);
            ObstacleSet<Real> set = make_obstacle_set<Real>(cfg);
            p.obstacles = set.host_view();
            for (py::ssize_t i = 0; i < n; ++i) {
                const Vec3<Real> x0{Real(start.at(i, 0)), Real(start.at(i, 1)), Real(start.at(i, 2))};
                Vec3<Real> x{Real(end.at(i, 0)), Real(end.at(i, 1)), Real(end.at(i, 2))};
                Vec3<Real> v{Real(velocity.at(i, 0)), Real(velocity.at(i, 1)), Real(velocity.at(i, 2))};
                keep_out_of_obstacles<true>(x0, x, v, p);
                x_out.mutable_at(i, 0) = x.x; x_out.mutable_at(i, 1) = x.y; x_out.mutable_at(i, 2) = x.z;
                v_out.mutable_at(i, 0) = v.x; v_out.mutable_at(i, 1) = v.y; v_out.mutable_at(i, 2) = v.z;
            }
        };
        precision == "float64" ? probe(double{}) : probe(float{});
        return py::make_tuple(x_out, v_out);
    }, py::arg("config"), py::arg("start"), py::arg("end"), py::arg("velocity"), py::arg("precision"),
       "where the obstacles (effects.hpp: keep_out_of_obstacles) put particles that moved from start to end, "
       "and their velocities after");
    m.def("step_limit", [](const SceneConfig& cfg, double v2max, double a2max) {
        const SimParams<double> p = make_params<double>(cfg);
        int limiter = kLimitMax;
        const double dt = step_limit(v2max, a2max, std::numeric_limits<double>::infinity(), p, limiter);
        return py::make_tuple(dt, kStepLimiterNames[limiter]);
    }, py::arg("config"), py::arg("v2max"), py::arg("a2max"),
       "the stable step (stages.hpp: step_limit) for these largest squared speed and acceleration, and which limit sets it");
    m.def("grid_cells", [](const std::array<double, 3>& box_min, const std::array<double, 3>& box_max, double h) {
        SceneConfig c;
        set3(c.box_min, box_min);
        set3(c.box_max, box_max);
        c.smoothing_radius = h;
        return make_grid_shape(c).cells();  // throws (ValueError) beyond kMaxGridCells
    }, "cells of the neighbour grid over this box; ValueError if its keys cannot hold them");
    m.def("grid_layout", [](const std::array<double, 3>& box_min, const std::array<double, 3>& box_max, double h) {
        SceneConfig c;
        set3(c.box_min, box_min);
        set3(c.box_max, box_max);
        c.smoothing_radius = h;
        return std::string(grid_is_tiled(make_grid_shape(c)) ? "tiled" : "dense");
    }, "where the grid over this box keeps its cell starts (params.hpp): 'dense' or 'tiled' (SPHCORE_GRID may force one)");
    m.attr("MAX_GRID_CELLS") = kMaxGridCells;
    m.attr("MAX_DENSE_GRID_CELLS") = kMaxDenseGridCells;
    // the effects a scene can list (effects.hpp: kEffectNames), in order, as (name, bit) pairs; and
    // the compiled ones by name: SceneConfig.effects is their OR
    py::list effects;
    py::dict effect_bits;
    for (const EffectName& e : kEffectNames) {
        effects.append(py::make_tuple(e.name, e.bit));
        if (e.bit != 0u) effect_bits[e.name] = e.bit;
    }
    effect_bits["monaghan_pressure"] = unsigned(kMonaghanPressure);  // scene pressure_force, not an effect
    effect_bits["meshes_or_motion"] = unsigned(kMeshesOrMotion);  // a mesh or moving obstacle, not an effect
    m.attr("EFFECTS") = py::tuple(effects);
    m.attr("EFFECT_BITS") = effect_bits;
    m.attr("CELL_OVERSIZE") = kCellOversize;

    m.def("cuda_usable", []() {
        std::string why;
        const bool ok = cuda_usable(why);
        return py::make_tuple(ok, why);
    });
    m.def("cuda_device_name", &cuda_device_name);

    m.def("build_info", []() {
        py::dict d;
        d["version"] = SPHCORE_VERSION;
#if defined(__clang__)
        d["compiler"] = std::string("clang ") + __clang_version__;
#elif defined(__GNUC__)
        d["compiler"] = std::string("g++ ") + __VERSION__;
#else
        d["compiler"] = "unknown";
#endif
        d["openmp_threads"] = omp_get_max_threads();
        d["cpu_flags"] = SPHCORE_CPU_FLAGS;
#ifdef SPHCORE_WITH_CUDA
        d["cuda_compiled"] = true;
#else
        d["cuda_compiled"] = false;
#endif
        d["cuda"] = cuda_build_description();
        d["precisions"] = py::make_tuple("float32", "float64");
        d["max_grid_cells"] = kMaxGridCells;
        d["max_dense_grid_cells"] = kMaxDenseGridCells;
        d["sum_lanes"] = kSumLanes;
        return d;
    });
    bind_motion(m);
}
