// Compiled unit tests of the shared physics headers and the CPU backend (run by ctest).
// Each check holds the code against an independent reference: quadrature, finite differences,
// brute force, or a hand-derived two-particle step.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <random>
#include <set>
#include <string>
#include <utility>
#include <vector>

#include "sphcore/cell_list.hpp"
#include "sphcore/kernels.hpp"
#include "sphcore/motion.hpp"
#include "sphcore/neighbour_masks.hpp"
#include "sphcore/probe.hpp"
#include "sphcore/solver.hpp"
#include "sphcore/stages.hpp"

using namespace sphcore;

namespace {

int g_failures = 0;
int g_checks = 0;

void check(bool ok, const std::string& what) {
    ++g_checks;
    if (!ok) {
        ++g_failures;
        std::printf("  FAILED: %s\n", what.c_str());
    }
}

void check_close(double got, double want, double rel, const std::string& what) {
    const double err = std::abs(got - want) / std::max(std::abs(want), 1e-300);
    check(err <= rel, what + ": got " + std::to_string(got) + ", want " + std::to_string(want) + " (rel " +
                          std::to_string(err) + " > " + std::to_string(rel) + ")");
}

const double kRefPi = 3.14159265358979323846;

// Independent references in double, written from the paper's formulas (not from kernels.hpp).
double ref_w_spiky(double r, double h) { return r < h ? 15.0 / (kRefPi * std::pow(h, 6)) * std::pow(h - r, 3) : 0.0; }
double ref_w_visc(double r, double h) {
    return r < h ? 15.0 / (2 * kRefPi * h * h * h) * (-r * r * r / (2 * h * h * h) + r * r / (h * h) + h / (2 * r) - 1) : 0.0;
}

template <class Real>
void test_poly6_normalised(double rel) {
    const double h = 0.02;
    const auto k = make_kernel_coeffs<Real>(h);
    // integral of W over the ball = int_0^h 4 pi r^2 W(r) dr, composite Simpson with 2000 panels
    const int n = 2000;
    double sum = 0;
    for (int i = 0; i <= n; ++i) {
        const double r = h * i / n;
        const double wgt = (i == 0 || i == n) ? 1 : (i % 2 ? 4 : 2);
        sum += wgt * 4 * kRefPi * r * r * double(w_poly6(Real(r * r), k));
    }
    sum *= h / n / 3;
    check_close(sum, 1.0, rel, std::string("poly6 integrates to 1 (") + (sizeof(Real) == 4 ? "float" : "double") + ")");
    check(w_poly6(Real(h * h), k) == Real(0) && w_poly6(Real(1.5 * h * h), k) == Real(0), "poly6 vanishes at and beyond h");
    // the kernel from its gap's positive part (no select): a NaN distance weighs nothing, as the
    // select's did, and inside the support the shape is (h^2 - r^2)^3 (the density sums' term)
    check(w_poly6(std::numeric_limits<Real>::quiet_NaN(), k) == Real(0), "poly6 of a NaN distance is 0");
    const double r2 = 0.3 * h * h, shape = std::pow(h * h - r2, 3);
    check_close(double(poly6_shape_of_gap(support_gap(Real(r2), k))), shape, sizeof(Real) == 4 ? 1e-6 : 1e-14,
                "poly6's shape is (h^2 - r^2)^3");
    check_close(double(w_poly6(Real(r2), k)), 315.0 / (64 * kRefPi * std::pow(h, 9)) * shape, sizeof(Real) == 4 ? 1e-6 : 1e-14,
                "poly6 is its constant times its shape");
}

void test_spiky_gradient() {
    const double h = 0.02;
    const auto k = make_kernel_coeffs<double>(h);
    for (double frac : {0.05, 0.2, 0.5, 0.8, 0.97}) {
        const double r = frac * h, eps = 1e-7 * h;
        const double fd = (ref_w_spiky(r + eps, h) - ref_w_spiky(r - eps, h)) / (2 * eps);  // dW/dr
        // grad W = s * r_vec, so its radial component is s * r
        check_close(grad_spiky_over_r(r * r, r, k) * r, fd, 1e-6, "spiky gradient vs finite differences at r/h=" + std::to_string(frac));
    }
    check(grad_spiky_over_r(0.0, 0.0, k) == 0.0, "spiky gradient is zero for coincident points");
    check(grad_spiky_over_r(h * h, h, k) == 0.0, "spiky gradient is zero at the support's edge");
}

void test_viscosity_laplacian() {
    const double h = 0.02;
    const auto k = make_kernel_coeffs<double>(h);
    for (double frac : {0.1, 0.3, 0.6, 0.9}) {
        const double r = frac * h, e = 1e-4 * r;  // the 1/r term needs e << r
        // radial Laplacian (1/r^2) d/dr (r^2 dW/dr), by nested central differences
        auto dwdr = [&](double s) { return (ref_w_visc(s + e, h) - ref_w_visc(s - e, h)) / (2 * e); };
        const double lap = ((r + e) * (r + e) * dwdr(r + e) - (r - e) * (r - e) * dwdr(r - e)) / (2 * e) / (r * r);
        check_close(lap_viscosity(r * r, r, k), lap, 1e-4, "viscosity Laplacian vs finite differences at r/h=" + std::to_string(frac));
        check_close(lap_viscosity(r * r, r, k), 45.0 / (kRefPi * std::pow(h, 6)) * (h - r), 1e-12, "viscosity Laplacian formula");
    }
}

SceneConfig box_scene(double size, double h) {
    SceneConfig s;
    s.smoothing_radius = h;
    for (int a = 0; a < 3; ++a) { s.box_min[a] = 0.0; s.box_max[a] = size; }
    return s;
}

void test_grid_pairs_match_brute_force() {
    std::mt19937 rng(7);
    const double h = 0.02;
    const SceneConfig s = box_scene(0.1, h);
    for (int trial = 0; trial < 4; ++trial) {
        const int n = 400;
        std::vector<double> x(3 * n);
        std::uniform_real_distribution<double> u(0.0, 0.1);
        for (auto& v : x) v = u(rng);
        if (trial == 1)  // on cell borders: multiples of h
            for (auto& v : x) v = h * std::floor(v / h);
        if (trial == 2)  // all in one cell
            for (auto& v : x) v = 0.041 + 0.0189 * (v / 0.1);
        if (trial == 3)  // a single point
            x.resize(3);
        const std::size_t m = x.size() / 3;
        std::set<std::pair<unsigned, unsigned>> want, got;
        for (unsigned i = 0; i < m; ++i)
            for (unsigned j = i + 1; j < m; ++j) {
                const float dx = float(x[3 * i]) - float(x[3 * j]), dy = float(x[3 * i + 1]) - float(x[3 * j + 1]),
                            dz = float(x[3 * i + 2]) - float(x[3 * j + 2]);
                if (norm2(dx, dy, dz) < float(h * h)) want.insert({i, j});
            }
        for (bool pruned : {false, true}) {
            const auto pairs = probe_grid_pairs<float>(s, x.data(), m, pruned);
            got.clear();
            for (std::size_t p = 0; p < pairs.size(); p += 2) got.insert({pairs[p], pairs[p + 1]});
            check(got == want && pairs.size() / 2 == want.size(),
                  std::string(pruned ? "pruned " : "") + "grid pairs equal brute force, trial " + std::to_string(trial) +
                      " (" + std::to_string(want.size()) + " pairs)");
        }
    }
}

// The tiled cell list against counting by hand: random keys (clustered, so that most tiles are
// empty and some are crowded; a grid whose rows do not align with tiles), sorted by (key, index),
// and every column range of up to a tile's width holding exactly the particles of its columns.
void test_tiled_cell_list_matches_counting() {
    std::mt19937 rng(11);
    const GridShape g{37, 40, 30};  // 148 columns a row: tiles run on across rows
    const GridKey columns = GridKey(g.columns());
    for (int trial = 0; trial < 20; ++trial) {
        const std::size_t n = trial == 0 ? 1 : 50 + 97 * std::size_t(trial);
        std::vector<GridKey> keys(n);
        std::uniform_int_distribution<GridKey> any(0, columns - 1);
        const GridKey centre = any(rng);
        std::uniform_int_distribution<int> near(-40, 40);
        for (std::size_t i = 0; i < n; ++i) {
            // mostly a cluster; some anywhere (most tiles empty), some on a tile's first or last column
            const unsigned pick = rng() % 8;
            const long long k = pick < 5 ? (long long)centre + near(rng)
                                : pick < 6 ? (long long)any(rng)
                                           : (long long)((any(rng) | (kTileColumns - 1)) - (pick == 6 ? kTileColumns - 1 : 0));
            keys[i] = GridKey(std::min<long long>(std::max<long long>(k, 0), (long long)columns - 1));
        }
        CellList dense(g, false), tiled(g, true);
        std::vector<std::uint32_t> order_dense(n), order_tiled(n);
        dense.build(keys.data(), n, order_dense.data());
        tiled.build(keys.data(), n, order_tiled.data());
        std::vector<std::uint32_t> want(n);
        for (std::size_t i = 0; i < n; ++i) want[i] = std::uint32_t(i);
        std::stable_sort(want.begin(), want.end(), [&](std::uint32_t a, std::uint32_t b) { return keys[a] < keys[b]; });
        check(order_dense == want && order_tiled == want, "cell lists sort by (key, index), trial " + std::to_string(trial));
        // particles of columns < k, counted by hand
        std::vector<unsigned> below(std::size_t(columns) + 1, 0);
        for (const GridKey k : keys) ++below[std::size_t(k) + 1];
        for (std::size_t c = 1; c < below.size(); ++c) below[c] += below[c - 1];
        bool ranges_ok = true;
        for (GridKey first = 0; first < columns; ++first)
            for (GridKey last = first + 1; last <= std::min(columns, first + kTileColumns); ++last) {
                unsigned b = 0, e = 0, bd = 0, ed = 0;
                column_range(tiled.view(), first, last, b, e);
                column_range(dense.view(), first, last, bd, ed);
                const unsigned want_count = below[std::size_t(last)] - below[std::size_t(first)];
                // an empty range may start anywhere; a full one exactly where its particles do
                const bool ok = e - b == want_count && (want_count == 0 || b == below[std::size_t(first)]) && bd == below[std::size_t(first)] &&
                                ed == below[std::size_t(last)];
                ranges_ok = ranges_ok && ok;
            }
        check(ranges_ok, "tiled and dense column ranges hold their columns' particles, trial " + std::to_string(trial));
        check(tiled.starts().size() == tiled.tiles().size() * kTileColumns + 1 && tiled.tiles().size() <= n,
              "the tiled starts follow the occupied tiles, trial " + std::to_string(trial));
    }
}

// Two particles at distance r along x, at rest, no gravity: one step by hand.
void test_two_particle_step() {
    SceneConfig s = box_scene(1.0, 0.02);
    s.gravity[1] = 0.0;
    const double r = 0.012, m = s.particle_mass, h = s.smoothing_radius;
    const double x[6] = {0.5, 0.5, 0.5, 0.5 + r, 0.5, 0.5}, v[6] = {0, 0, 0, 0, 0, 0};
    auto solver = make_cpu_solver(s, Precision::Float64, x, v, 2);
    const double w0 = 315.0 / (64 * kRefPi * std::pow(h, 9)) * std::pow(h * h, 3);
    const double wr = 315.0 / (64 * kRefPi * std::pow(h, 9)) * std::pow(h * h - r * r, 3);
    const double rho = m * (w0 + wr), p = s.gas_constant * (rho - s.rest_density);
    // force on particle 0 from 1: -m (2p)/(2 rho) * gradW, gradW = -45/(pi h^6)(h-r)^2 * (x0-x1)/r
    const double grad_x = -45.0 / (kRefPi * std::pow(h, 6)) * (h - r) * (h - r) * (-1.0);
    const double a0 = -m * p / rho * grad_x / rho;
    solver->step(1);
    double xs[6], rhos[2];
    solver->read(Field::Positions, xs);
    solver->read(Field::Densities, rhos);
    check_close(rhos[0], rho, 1e-12, "two-particle density");
    const double dt = s.time_step;
    check_close(xs[0] - 0.5, a0 * dt * dt, 1e-9, "two-particle displacement of particle 0");
    check_close(xs[3] - (0.5 + r), -a0 * dt * dt, 1e-9, "two-particle displacement of particle 1 (equal and opposite)");
}

void test_momentum_conserved() {
    SceneConfig s = box_scene(0.2, 0.02);
    s.gravity[1] = 0.0;
    s.walls = false;
    std::mt19937 rng(3);
    std::uniform_real_distribution<double> u(0.0, 1.0);
    const int n = 512;
    std::vector<double> x(3 * n), v(3 * n);
    for (int i = 0; i < n; ++i) {
        x[3 * i] = 0.05 + 0.01 * (i % 8) + 0.002 * u(rng);
        x[3 * i + 1] = 0.05 + 0.01 * ((i / 8) % 8) + 0.002 * u(rng);
        x[3 * i + 2] = 0.05 + 0.01 * (i / 64) + 0.002 * u(rng);
        for (int a = 0; a < 3; ++a) v[3 * i + a] = u(rng) - 0.5 + (a == 0 ? 0.3 : 0.0);
    }
    auto solver = make_cpu_solver(s, Precision::Float64, x.data(), v.data(), n);
    auto momentum = [&](double out[3]) {
        std::vector<double> vv(3 * n);
        solver->read(Field::Velocities, vv.data());
        out[0] = out[1] = out[2] = 0;
        for (int i = 0; i < n; ++i)
            for (int a = 0; a < 3; ++a) out[a] += vv[3 * i + a];
    };
    double p0[3], p1[3];
    momentum(p0);
    solver->step(200);
    momentum(p1);
    const double norm = std::sqrt(p0[0] * p0[0] + p0[1] * p0[1] + p0[2] * p0[2]);
    double diff = 0;
    for (int a = 0; a < 3; ++a) diff += (p1[a] - p0[a]) * (p1[a] - p0[a]);
    check(std::sqrt(diff) / norm < 1e-10, "momentum conserved without gravity and walls (rel " + std::to_string(std::sqrt(diff) / norm) + ")");
}

// The neighbour masks' bit stream against a plain vector of bits: rows of random lengths (0 to 32
// bits) written by several interleaved threads (stride) and read back; past the capacity, ones.
void test_neighbour_mask_stream() {
    std::mt19937 rng(7);
    const unsigned threads = 3, capacity = 4;
    for (int trial = 0; trial < 200; ++trial) {
        std::vector<unsigned> words(capacity * threads, 0xdeadbeefu);
        std::vector<std::vector<unsigned>> lengths(threads), rows(threads);
        for (unsigned g = 0; g < threads; ++g) {
            const int n_rows = int(rng() % 12);
            for (int r = 0; r < n_rows; ++r) {
                const unsigned count = rng() % 33;
                lengths[g].push_back(count);
                rows[g].push_back(unsigned(rng()) & low_bits(count));
            }
        }
        for (unsigned g = 0; g < threads; ++g) {  // thread g's words at g, g + threads, ...
            NeighbourMaskWriter writer(words.data() + g, threads, capacity);
            for (std::size_t r = 0; r < rows[g].size(); ++r) writer.append(rows[g][r], lengths[g][r]);
            writer.finish();
        }
        for (unsigned g = 0; g < threads; ++g) {
            NeighbourMaskReader reader(words.data() + g, threads, capacity);
            unsigned at = 0;  // bits read so far
            bool same = true;
            for (std::size_t r = 0; r < rows[g].size(); ++r) {
                const unsigned count = lengths[g][r];
                unsigned want = 0;
                for (unsigned b = 0; b < count; ++b) {
                    const bool bit = at + b < 32 * capacity ? (rows[g][r] >> b) & 1u : true;
                    want |= unsigned(bit) << b;
                }
                same = same && reader.take(count) == want;
                at += count;
            }
            check(same, "mask stream of thread " + std::to_string(g) + " in trial " + std::to_string(trial) +
                            " reads back what was written (ones past " + std::to_string(32 * capacity) + " bits)");
        }
    }
}

}  // namespace

// motion.hpp's sin_cos_deg against sinl and cosl (a 64-bit significand) of the angle reduced
// exactly in long double, to r - 90 q with |r - 90 q| <= 45 (r = fmod(angle, 360) is exact, and so
// is the subtraction), then turned into radians: the reference's own error (below 1e-19 of the
// value) is far below an ulp of the double results. Wanted: within one ulp, over small and large
// angles, near the quadrants' edges and near the zeros; exact at multiples of 90; odd and even to
// the bit.
long double ref_sin_cos_deg(double degrees, bool cosine) {
    const long double r = std::fmod(static_cast<long double>(degrees), 360.0L);
    const long double q = std::nearbyint(r / 90.0L);
    const long double x = (r - 90.0L * q) * (3.141592653589793238462643383279502884L / 180.0L);
    const long double sn = std::sin(x), cs = std::cos(x);
    switch ((static_cast<int>(q) % 4 + 4) % 4) {
        case 0: return cosine ? cs : sn;
        case 1: return cosine ? -sn : cs;
        case 2: return cosine ? -cs : -sn;
        default: return cosine ? sn : -cs;
    }
}

void test_sin_cos_deg() {
    std::mt19937_64 rng(42);
    std::vector<double> angles;
    for (double range : {1.0, 45.0, 360.0, 1e4, 1e6, 1e9, 1e12, 1e15}) {
        std::uniform_real_distribution<double> u(-range, range);
        for (int k = 0; k < 20000; ++k) angles.push_back(u(rng));
    }
    std::uniform_real_distribution<double> tiny(-1e-6, 1e-6);
    for (int k = -40; k <= 40; ++k)  // around multiples of 45 degrees: the quadrants' edges and the zeros
        for (int j = 0; j < 200; ++j) angles.push_back(45.0 * k + tiny(rng));
    for (int e = -30; e < 52; ++e) angles.push_back(std::ldexp(1.0, e) * 1.2345);
    double worst = 0;
    for (double a : angles) {
        double s, c;
        sin_cos_deg(a, s, c);
        for (int which = 0; which < 2; ++which) {
            const long double want = ref_sin_cos_deg(a, which == 1);
            const double got = which ? c : s;
            const double w = std::abs(double(want));
            const double ulp = std::nextafter(w, 2.0) - w;
            // one ulp, or the reference's own floor where the value is near 0
            const double err = double(std::abs(static_cast<long double>(got) - want)) / std::max(ulp, 1e-19);
            worst = std::max(worst, err);
            if (err > 1.0) {
                check(false, std::string(which ? "cos" : "sin") + "(" + std::to_string(a) + " deg) off by " +
                                 std::to_string(err) + " ulp");
                return;
            }
        }
    }
    std::printf("  sin_cos_deg: %zu angles, worst %.3f ulp\n", angles.size(), worst);
    for (int k = -8; k <= 8; ++k) {  // exact at multiples of 90 degrees
        double s, c;
        sin_cos_deg(90.0 * k, s, c);
        const int q = ((k % 4) + 4) % 4;
        const double want_s = q == 1 ? 1.0 : q == 3 ? -1.0 : 0.0, want_c = q == 0 ? 1.0 : q == 2 ? -1.0 : 0.0;
        check(s == want_s && c == want_c, "sin and cos of " + std::to_string(90 * k) + " degrees exact");
    }
    bool symmetric = true;
    for (std::size_t k = 0; k < angles.size(); k += 7) {
        double s1, c1, s2, c2;
        sin_cos_deg(angles[k], s1, c1);
        sin_cos_deg(-angles[k], s2, c2);
        symmetric = symmetric && s2 == -s1 && c2 == c1;
    }
    check(symmetric, "sin_cos_deg odd and even to the bit");
}

// motion.hpp's body_point: the velocity it gives (omega x R (x0 - c) + d') is the time derivative
// of the position it gives, by centred differences, for a ramped oscillating rotation about a
// tilted axis and for a path that turns about all three axes.
void test_body_point_velocity() {
    Motion flap;
    flap.kind = kMotionRotation;
    const double n = std::sqrt(14.0);
    flap.axis[0] = 1 / n; flap.axis[1] = 2 / n; flap.axis[2] = 3 / n;
    flap.pivot[0] = 0.3; flap.pivot[1] = -0.2; flap.pivot[2] = 0.1;
    flap.amplitude = 25; flap.period = 1.7; flap.phase = 30; flap.ramp = 2.0; flap.start = 0.25;
    Motion path;
    path.kind = kMotionPath;
    path.pivot[0] = 0.5; path.pivot[1] = 0.5; path.pivot[2] = 0.5;
    path.path_rows = 3;
    const double table[3 * kPathColumns] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                            1.0, 0.1, 0.0, -0.2, 30.0, -20.0, 45.0,
                                            2.5, 0.1, 0.2, 0.0, 400.0, 10.0, -700.0};
    const double x0[3] = {0.9, 0.1, -0.4}, h = 1e-6;
    for (const Motion* m : {&flap, &path}) {
        for (double t : {0.3, 0.77, 1.9, 2.2, 3.1}) {
            double x[3], v[3], xp[3], xm[3], unused[3];
            body_point(*m, body_pose(*m, table, t), x0, x, v);
            body_point(*m, body_pose(*m, table, t + h), x0, xp, unused);
            body_point(*m, body_pose(*m, table, t - h), x0, xm, unused);
            for (int i = 0; i < 3; ++i)
                check(std::abs((xp[i] - xm[i]) / (2 * h) - v[i]) < 1e-6 * (1 + std::abs(v[i])),
                      "body_point velocity is the derivative of its position (kind " + std::to_string(m->kind) +
                          ", t = " + std::to_string(t) + ", component " + std::to_string(i) + ")");
        }
    }
}

int main() {
    const std::vector<std::pair<const char*, std::function<void()>>> tests = {
        {"poly6 normalised (double)", [] { test_poly6_normalised<double>(1e-6); }},
        {"poly6 normalised (float)", [] { test_poly6_normalised<float>(1e-3); }},
        {"spiky gradient", test_spiky_gradient},
        {"viscosity laplacian", test_viscosity_laplacian},
        {"grid pairs", test_grid_pairs_match_brute_force},
        {"tiled cell list", test_tiled_cell_list_matches_counting},
        {"two-particle step", test_two_particle_step},
        {"momentum", test_momentum_conserved},
        {"neighbour mask stream", test_neighbour_mask_stream},
        {"sin and cos in degrees", test_sin_cos_deg},
        {"body point velocity", test_body_point_velocity},
    };
    for (const auto& [name, fn] : tests) {
        const int before = g_failures;
        fn();
        std::printf("%s %s\n", g_failures == before ? "ok  " : "FAIL", name);
    }
    std::printf("%d passed, %d failed\n", g_checks - g_failures, g_failures);
    return g_failures == 0 ? 0 : 1;
}
