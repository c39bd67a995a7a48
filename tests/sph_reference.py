"""Independent float64 references for the tests: the Mueller 2003 model of the seed, written
directly from the equations with dense O(N^2) NumPy arrays (no grid, no shared code with the core).

    rho_i = sum_j m W_poly6(r_ij, h)                  (j = i included)
    p_i   = k (rho_i - rho0)   (equation_of_state = "tait": rho0 c0^2 / 7 ((rho_i / rho0)^7 - 1), c0 = sound_speed)
    F_i   = - sum_{j!=i} m (p_i + p_j) / (2 rho_j) grad W_spiky(r_ij, h)
            (pressure_force = "monaghan": - sum_{j!=i} rho_i m (p_i / rho_i^2 + p_j / rho_j^2) grad W_spiky)
            + mu sum_{j!=i} m (v_j - v_i) / rho_j lap W_visc(r_ij, h)
            - rho_i sum_{j!=i} m Pi_ij grad W_spiky(r_ij, h)
            + rho_i g
    Pi_ij = alpha c h max(-v_ij.x_ij, 0) / ((r^2 + 0.01 h^2) (rho_i + rho_j) / 2), c = sqrt(k)
          (Monaghan 1992 artificial viscosity; alpha = artificial_viscosity, 0 by default; c0 with Tait)
    a_i = F_i / rho_i ; v += a dt ; x += (v + u_i) dt ; walls per axis (clamp, v_axis *= damping)
    u_i = eps sum_{j!=i} m (v_j - v_i) W_poly6(r_ij, h) / ((rho_i + rho_j) / 2), with the velocities of
          the start of the step (XSPH, Monaghan 1989; eps = xsph, 0 by default)
    surface tension (Akinci et al. 2013; gamma = surface_tension, 0 by default), added to a_i:
      n_i = h sum_j m / rho_j grad W_spiky(r_ij, h)
      a_i += -gamma sum_{j!=i} 2 rho0 / (rho_i + rho_j) (m C(r_ij) (x_i - x_j) / r_ij + n_i - n_j)
      C(r) = 32 / (pi h^9) ((h - r)^3 r^3 if 2 r > h, else 2 (h - r)^3 r^3 - h^6 / 64), 0 beyond h
    with clamp_negative_pressure, p_i = max(p_i, 0)
    obstacles (Akinci et al. 2012), static boundary particles b at `boundary` (none by default):
      Psi_b = rho0 / sum_k W_poly6(x_b - x_k, h)    (k: boundary particles, b included)
      rho_i += sum_b Psi_b W_poly6(r_ib, h)
      F_i   += - sum_b Psi_b max(p_i, 0) / rho_i grad W_spiky(r_ib, h) (twice that with "monaghan") + mu sum_b Psi_b / rho0 (0 - v_i) lap W_visc(r_ib, h)
      and a particle inside an obstacle box (`boxes`: (min, max) pairs) after the move is put on its
      nearest face that is not on a wall, its velocity into that face times wall_damping (after the walls)

DFSPH (Bender & Koschier 2015, 2017, "Divergence-free SPH"), dfsph_step(): no equation of state; the
pressures are what two implicit (Jacobi) solves find, one making the velocity field divergence-free,
one making the predicted density rho0. Its pair terms use the spiky kernel's gradient (as the seed's
pressure force; K = 315 / (64 pi h^9) below is poly6's, for the walls):
    grad W_ij = grad_i W_spiky(x_i - x_j, h) = -45 / (pi h^6) (h - r_ij)^2 (x_i - x_j) / r_ij
                (r_ij < h; 0 for j = i and coincident points, r_ij < 1e-6 h)
    analytic walls (walls and wall_boundary = "analytic"): each box face with dist < h (dist = x_i,a -
    box_min_a with inward normal n = +e_a, or box_max_a - x_i,a with n = -e_a; d = max(dist, 0),
    u = d / h) stands for fluid at rest density filling the half-space beyond it:
      rho_i += rho0 phi(d),  phi(d) = (pi K / 4) int_d^h (h^2 - z^2)^4 dz = (315/256) (128/315 - G(u)),
      G(u) = u - 4u^3/3 + 6u^5/5 - 4u^7/7 + u^9/9     (phi(0) = 1/2, phi(h) = 0)
      grad_i (rho0 phi(d)) = -rho0 push(d) n,  push(d) = -dphi/dd = (315 / (256 h)) (1 - u^2)^4
    rho_i   = sum_j m W_poly6(r_ij) + sum_b Psi_b W_poly6(r_ib) + the faces' rho0 phi(d)
    gs_i    = sum_b Psi_b grad W_ib - sum_faces rho0 push(d) n     (the static part of grad_i rho_i)
    g_i     = sum_j m grad W_ij + gs_i          (grad_i rho_i, but for the fluid's kernel being spiky's)
    D_i     = max(g_i . (g_i + gs_i), 0) + sum_j |m grad W_ij|^2
    alpha_i = 1 / D_i, or 0 where D_i <= 1e-6 (m Gmax)^2, Gmax = 45 / (pi h^4) = max |grad W|
    source(v):   div_i = sum_j m (v_i - v_j) . grad W_ij + v_i . gs_i           (= D rho_i / Dt)
    apply(v, k): v_i -= dt (sum_j m (k_i + k_j) grad W_ij + 2 k_i gs_i)         (all i at once)
      (Monaghan's symmetric pressure acceleration with p_i = rho_i^2 k_i; the static boundary's
      pressure mirrors the particle's, k_b = k_i, so its pair terms sum to 2 k_i gs_i; k_i alone
      changes div_i by -dt k_i (g_i . (g_i + gs_i) + sum_j |m grad W_ij|^2), which alpha_i inverts
      where g_i . (g_i + gs_i) >= 0)
    1. divergence solve (dfsph_divergence_free), on the step's start velocities, warm-started from
       the last step's kappa_v (0 at the start): kappa_v_i = kappa_v_i / 2 where s_i > 0, else 0;
       v = apply(v, kappa_v); then s_i = max(div_i dt - c max(rho0 - rho_i, 0), 0) (c:
       dfsph_recompression, the share of its deficit a particle may regain in a step),
       k_i = s_i alpha_i / dt^2, E = mean_i(s_i / rho0);
       apply (adding k to kappa_v) and recompute at least once, until E <= dfsph_divergence_tolerance
       or dfsph_max_iterations
    2. v* = v + dt a_np, a_np = step()'s a_i with p = 0 (viscosity, artificial viscosity, surface
       tension, gravity, the obstacles' viscosity), less, with analytic walls, the share of g that
       their fluid at rest holds up for a particle with rho_i > rho0 (analytic_walls_held); u_i
       (XSPH) from v
    3. density solve on v*, warm-started from the last step's kappa (p / rho^2, 0 at the start):
       kappa_i = kappa_i / 2 where rho_i + dt div_i(v*) > rho0, else 0; v* = apply(v*, kappa); then
       rho*_i = rho_i + dt div_i, s_i = max(rho*_i - rho0, 0), k_i = s_i alpha_i / dt^2, E = mean_i(s_i / rho0);
       at least 2 iterations, until E <= dfsph_density_tolerance or dfsph_max_iterations, each
       applying k and adding it to kappa; p_i = rho_i^2 (kappa_i + kappa_v_i)
    4. x += dt (v* + u), then the walls and the obstacles' boxes as in step(); v = v* after them
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np


@dataclass
class Params:
    rest_density: float
    gas_constant: float
    viscosity: float
    particle_mass: float
    smoothing_radius: float
    time_step: float
    gravity: tuple
    walls: bool
    wall_damping: float
    box_min: tuple
    box_max: tuple
    artificial_viscosity: float = 0.0
    xsph: float = 0.0
    surface_tension: float = 0.0
    clamp_negative_pressure: bool = False
    pressure_force: str = "seed"
    equation_of_state: str = "linear"
    sound_speed: float = 0.0
    boundary: np.ndarray | None = None
    boxes: tuple = ()
    wall_boundary: str = "seed"  # "seed" or "analytic" (only dfsph_step() has analytic walls)
    dfsph_density_tolerance: float = 1e-3
    dfsph_divergence_tolerance: float = 1e-3
    dfsph_max_iterations: int = 100
    dfsph_divergence_free: bool = True
    dfsph_recompression: float = 0.03

    def with_boundary(self, boundary, boxes=()) -> "Params":
        return dataclasses.replace(self, boundary=np.asarray(boundary, dtype=np.float64), boxes=tuple(boxes))

    @classmethod
    def of(cls, scene) -> "Params":
        """The scene's fields by name; the dfsph_* ones from its `dfsph` sub-table (dfsph_x from
        scene.dfsph.x). Where the scene has no `dfsph` (or no wall_boundary), their defaults."""
        values = {}
        dfsph = getattr(scene, "dfsph", None)
        for f, spec in cls.__dataclass_fields__.items():
            if f in ("boundary", "boxes"):
                continue
            if f.startswith("dfsph_"):
                key = f[len("dfsph_"):]
                if isinstance(dfsph, Mapping):
                    if key in dfsph:
                        values[f] = dfsph[key]
                elif dfsph is not None:
                    values[f] = getattr(dfsph, key)
            elif f == "wall_boundary":
                values[f] = getattr(scene, f, spec.default)
            else:
                values[f] = getattr(scene, f)
        return cls(**values)


def _poly6(r2, h):
    return np.where(r2 < h * h, 315.0 / (64.0 * math.pi * h**9) * (h * h - r2) ** 3, 0.0)


def boundary_psi(boundary: np.ndarray, P: Params) -> np.ndarray:
    d = boundary[:, None, :] - boundary[None, :, :]
    return P.rest_density / _poly6(np.einsum("ijk,ijk->ij", d, d), P.smoothing_radius).sum(axis=1)


def densities(x: np.ndarray, P: Params) -> np.ndarray:
    x = np.asarray(x, dtype=np.float64)
    d = x[:, None, :] - x[None, :, :]
    rho = P.particle_mass * _poly6(np.einsum("ijk,ijk->ij", d, d), P.smoothing_radius).sum(axis=1)
    if P.boundary is not None and len(P.boundary):
        db = x[:, None, :] - P.boundary[None, :, :]
        rho = rho + _poly6(np.einsum("ijk,ijk->ij", db, db), P.smoothing_radius) @ boundary_psi(P.boundary, P)
    return rho


def step(x: np.ndarray, v: np.ndarray, P: Params):
    """One step. Returns (x_new, v_new, rho, p, n_wall_hits), rho and p of the start of the step."""
    x = np.array(x, dtype=np.float64)
    v = np.array(v, dtype=np.float64)
    rho = densities(x, P)
    if P.equation_of_state == "tait":
        p = P.rest_density * P.sound_speed**2 / 7.0 * ((rho / P.rest_density) ** 7 - 1.0)
    else:
        p = P.gas_constant * (rho - P.rest_density)
    if P.clamp_negative_pressure:
        p = np.maximum(p, 0.0)
    a, u = _accelerations(x, v, rho, p, P)
    v = v + a * P.time_step
    x = x + (v + u) * P.time_step
    x, v, hits = _collide(x, v, P)
    return x, v, rho, p, hits


def _accelerations(x: np.ndarray, v: np.ndarray, rho: np.ndarray, p: np.ndarray, P: Params):
    """step()'s a_i (all forces over rho_i, plus surface tension) for densities rho and pressures p,
    and XSPH's u_i from the velocities v. Returns (a, u)."""
    n = len(x)
    h, m = P.smoothing_radius, P.particle_mass
    d = x[:, None, :] - x[None, :, :]  # r_vec = x_i - x_j
    r2 = np.einsum("ijk,ijk->ij", d, d)
    r = np.sqrt(r2)
    not_self = ~np.eye(n, dtype=bool)
    inside = (r2 < h * h) & not_self
    apart = inside & (r2 >= (1e-6 * h) ** 2)  # coincident particles exert no pressure force

    safe_r = np.where(apart, r, 1.0)
    grad_over_r = np.where(apart, -45.0 / (math.pi * h**6) * (h - r) ** 2 / safe_r, 0.0)
    if P.pressure_force == "monaghan":
        coef_p = -m * rho[:, None] * ((p / rho**2)[:, None] + (p / rho**2)[None, :]) * grad_over_r
    else:
        coef_p = -m * (p[:, None] + p[None, :]) / (2.0 * rho[None, :]) * grad_over_r
    f_pressure = np.einsum("ij,ijk->ik", coef_p, d)

    lap = np.where(inside, 45.0 / (math.pi * h**6) * (h - r), 0.0)
    coef_v = P.viscosity * m / rho[None, :] * lap
    dv = v[None, :, :] - v[:, None, :]  # v_j - v_i
    f_visc = np.einsum("ij,ijk->ik", coef_v, dv)

    # artificial viscosity, for approaching pairs: v_ij . x_ij < 0
    vdotx = np.einsum("ijk,ijk->ij", v[:, None, :] - v[None, :, :], d)
    c = P.sound_speed if P.equation_of_state == "tait" else math.sqrt(P.gas_constant)
    pi_ij = np.where(apart & (vdotx < 0), P.artificial_viscosity * c * h * -vdotx
                     / ((r2 + 0.01 * h * h) * 0.5 * (rho[:, None] + rho[None, :])), 0.0)
    f_av = rho[:, None] * np.einsum("ij,ijk->ik", -m * pi_ij * grad_over_r, d)

    f_grav = rho[:, None] * np.asarray(P.gravity, dtype=np.float64)[None, :]
    f_boundary = np.zeros_like(x)
    if P.boundary is not None and len(P.boundary):
        db = x[:, None, :] - P.boundary[None, :, :]  # x_i - x_b
        rb2 = np.einsum("ijk,ijk->ij", db, db)
        rb = np.sqrt(rb2)
        near = (rb2 < h * h) & (rb2 >= (1e-6 * h) ** 2)
        grad_b = np.where(near, -45.0 / (math.pi * h**6) * (h - rb) ** 2 / np.where(near, rb, 1.0), 0.0)
        psi = boundary_psi(P.boundary, P)[None, :]
        mirrored = 2.0 if P.pressure_force == "monaghan" else 1.0  # rho_i (p_i / rho_i^2 + p_i / rho_i^2)
        push = -psi * (mirrored * np.maximum(p, 0.0) / rho)[:, None] * grad_b
        f_boundary = np.einsum("ij,ijk->ik", push, db)
        lap_b = np.where(rb2 < h * h, 45.0 / (math.pi * h**6) * (h - rb), 0.0)
        f_boundary -= (P.viscosity / P.rest_density * (psi * lap_b).sum(axis=1))[:, None] * v
    a = (f_pressure + f_visc + f_av + f_grav + f_boundary) / rho[:, None]
    if P.surface_tension:
        normal = h * np.einsum("ij,ijk->ik", m / rho[None, :] * grad_over_r, d)
        big = np.where(apart, (h - r) ** 3 * r**3, 0.0)
        cohesion = 32.0 / (math.pi * h**9) * np.where(2 * r > h, big, 2 * big - h**6 / 64)
        k_ij = np.where(inside, 2 * P.rest_density / (rho[:, None] + rho[None, :]), 0.0)
        pull = np.einsum("ij,ijk->ik", k_ij * np.where(apart, m * cohesion / safe_r, 0.0), d)
        curvature = k_ij.sum(axis=1)[:, None] * normal - k_ij @ normal
        a = a - P.surface_tension * (pull + curvature)
    w = np.where(inside, 315.0 / (64.0 * math.pi * h**9) * (h * h - r2) ** 3, 0.0)
    u = P.xsph * np.einsum("ij,ijk->ik", m * w / (0.5 * (rho[:, None] + rho[None, :])), dv)
    return a, u


def _collide(x: np.ndarray, v: np.ndarray, P: Params):
    """The end of a step, after the move: the walls, then the obstacles' boxes (in place).
    Returns (x, v, n_wall_hits)."""
    hits = 0
    if P.walls:
        for ax in range(3):
            lo, hi = P.box_min[ax], P.box_max[ax]
            below = x[:, ax] < lo
            x[below, ax] = lo
            v[below, ax] *= P.wall_damping
            above = x[:, ax] > hi
            x[above, ax] = hi
            v[above, ax] *= P.wall_damping
            hits += int(below.sum() + above.sum())
    for lo, hi in P.boxes:
        for i in np.nonzero(np.all((x > lo) & (x < hi), axis=1))[0]:
            exits = [(x[i, a] - lo[a], a, False) for a in range(3) if not (P.walls and lo[a] <= P.box_min[a])]
            exits += [(hi[a] - x[i, a], a, True) for a in range(3) if not (P.walls and hi[a] >= P.box_max[a])]
            _, a, up = min(exits, key=lambda e: e[0])
            x[i, a] = hi[a] if up else lo[a]
            if (v[i, a] < 0) if up else (v[i, a] > 0):
                v[i, a] *= P.wall_damping
    return x, v, hits


def analytic_walls(x: np.ndarray, P: Params):
    """The analytic walls' share of the density, rho0 phi(d) summed over the faces within h, and its
    gradient, -rho0 push(d) n summed likewise. Returns (rho_w (N,), grad_w (N, 3)); zeros unless
    P.walls and P.wall_boundary == "analytic"."""
    x = np.asarray(x, dtype=np.float64)
    rho_w = np.zeros(len(x))
    grad_w = np.zeros_like(x)
    if not (P.walls and P.wall_boundary == "analytic"):
        return rho_w, grad_w
    h, rho0 = P.smoothing_radius, P.rest_density
    for a in range(3):
        for dist, normal in ((x[:, a] - P.box_min[a], 1.0), (P.box_max[a] - x[:, a], -1.0)):
            near = dist < h
            u = np.where(near, np.maximum(dist, 0.0), h) / h  # u = 1 (phi = push = 0) beyond h
            g = u - 4.0 * u**3 / 3.0 + 6.0 * u**5 / 5.0 - 4.0 * u**7 / 7.0 + u**9 / 9.0
            rho_w += np.where(near, rho0 * 315.0 / 256.0 * (128.0 / 315.0 - g), 0.0)
            grad_w[:, a] -= np.where(near, rho0 * 315.0 / (256.0 * h) * (1.0 - u * u) ** 4, 0.0) * normal
    return rho_w, grad_w


def analytic_walls_held(x: np.ndarray, rho: np.ndarray, P: Params) -> np.ndarray:
    """The share of g that the analytic walls' fluid at rest holds up for each particle pressed
    against them (rho_i > rho0), (N,3): summed over the faces within h, N(u) (g.n) n + T(u) g_t, with
    the spiky gradient's half-space moments N(u) = (1 - u)^4 (10u^2 + 4u + 1) / 2 and
    T(u) = (1 - u)^5 (2u + 1) / 2 (stages.hpp; tests/test_validation.py checks them by quadrature)."""
    x = np.asarray(x, dtype=np.float64)
    held = np.zeros_like(x)
    if not (P.walls and P.wall_boundary == "analytic"):
        return held
    g = np.asarray(P.gravity, dtype=np.float64)
    h = P.smoothing_radius
    pressed = np.asarray(rho) > P.rest_density
    for a in range(3):
        for dist in (x[:, a] - P.box_min[a], P.box_max[a] - x[:, a]):
            u = np.clip(dist, 0.0, h) / h
            normal = 0.5 * (1 - u) ** 4 * (10 * u * u + 4 * u + 1)
            tangential = 0.5 * (1 - u) ** 5 * (2 * u + 1)
            share = np.where(np.arange(3) == a, normal[:, None], tangential[:, None]) * g[None, :]
            held += np.where((pressed & (dist < h))[:, None], share, 0.0)
    return held


def _grad_spiky(d: np.ndarray, h: float) -> np.ndarray:
    """grad W_spiky at the separations d (..., 3): -45 / (pi h^6) (h - r)^2 d / r for (1e-6 h)^2 <= r^2 < h^2,
    else 0 (coincident points: no direction)."""
    r2 = np.einsum("...k,...k->...", d, d)
    apart = (r2 < h * h) & (r2 >= (1e-6 * h) ** 2)
    r = np.sqrt(np.where(apart, r2, 1.0))
    coef = np.where(apart, -45.0 / (math.pi * h**6) * (h - r) ** 2 / r, 0.0)
    return coef[..., None] * d


class DFSPHFactors(NamedTuple):
    """What DFSPH's solves need at the positions of the step's start (module docstring)."""
    rho: np.ndarray    # (N,)      densities, with the boundary particles' and analytic walls' shares
    mgrad: np.ndarray  # (N, N, 3) m grad W_ij
    gs: np.ndarray     # (N, 3)    the static (boundary particles', walls') part of grad_i rho_i
    g: np.ndarray      # (N, 3)    grad_i rho_i
    D: np.ndarray      # (N,)      max(g_i . (g_i + gs_i), 0) + sum_j |m grad W_ij|^2
    alpha: np.ndarray  # (N,)      1 / D_i, 0 for a particle (nearly) without neighbours


def dfsph_factors(x: np.ndarray, P: Params) -> DFSPHFactors:
    x = np.asarray(x, dtype=np.float64)
    h, m = P.smoothing_radius, P.particle_mass
    rho_w, gs = analytic_walls(x, P)
    rho = densities(x, P) + rho_w
    mgrad = m * _grad_spiky(x[:, None, :] - x[None, :, :], h)
    if P.boundary is not None and len(P.boundary):
        grad_b = _grad_spiky(x[:, None, :] - P.boundary[None, :, :], h)
        gs = gs + np.einsum("b,ibk->ik", boundary_psi(P.boundary, P), grad_b)
    g = mgrad.sum(axis=1) + gs
    D = np.maximum(np.einsum("ik,ik->i", g, g + gs), 0.0) + np.einsum("ijk,ijk->i", mgrad, mgrad)
    # 1 / D_i blows up for a particle alone; below a millionth of one neighbour at the kernel's
    # steepest point it gets no pressure at all
    g_max = 45.0 / (math.pi * h**4)
    alpha = np.where(D > 1e-6 * (m * g_max) ** 2, 1.0 / np.where(D > 0, D, 1.0), 0.0)
    return DFSPHFactors(rho, mgrad, gs, g, D, alpha)


def dfsph_source(f: DFSPHFactors, vel: np.ndarray) -> np.ndarray:
    """div_i = sum_j m (v_i - v_j) . grad W_ij + v_i . gs_i, the rate of change of rho_i."""
    return np.einsum("ijk,ijk->i", f.mgrad, vel[:, None, :] - vel[None, :, :]) + np.einsum("ik,ik->i", vel, f.gs)


def dfsph_apply(f: DFSPHFactors, vel: np.ndarray, k: np.ndarray, dt: float) -> np.ndarray:
    """v_i - dt (sum_j m (k_i + k_j) grad W_ij + 2 k_i gs_i), for all i at once (Jacobi)."""
    return vel - dt * (np.einsum("ij,ijk->ik", k[:, None] + k[None, :], f.mgrad) + 2.0 * k[:, None] * f.gs)


def mean_error(errors: np.ndarray) -> float:
    """The mean of relative errors as the core sums them (dfsph.hpp, kErrorScale): each capped at 1
    and floored to units of 2^-32, so that a solve whose every error lies below one unit stops."""
    units = np.floor(np.minimum(errors, 1.0) * 2.0**32)
    return float(units.sum()) / 2.0**32 / len(errors)


def dfsph_divergence_solve(f: DFSPHFactors, v: np.ndarray, P: Params, kappa_v: np.ndarray | None = None):
    """The divergence-free solve on v, warm-started from kappa_v (None: 0). Returns (v, iterations,
    mean error, kappa_v)."""
    dt, rho0 = P.time_step, P.rest_density
    credit = P.dfsph_recompression * np.maximum(rho0 - f.rho, 0.0)  # of the deficit, regained a step

    def excess(vel):  # the density gain over the step beyond the credit: only compression is corrected
        return np.maximum(dfsph_source(f, vel) * dt - credit, 0.0)

    kappa_v = np.zeros(len(v)) if kappa_v is None else np.where(excess(v) > 0, 0.5 * kappa_v, 0.0)
    v = dfsph_apply(f, v, kappa_v, dt)

    def residual(vel):
        s = excess(vel)
        return s * f.alpha / dt**2, mean_error(s / rho0)

    k, error = residual(v)
    it = 0
    while (it < 1 or error > P.dfsph_divergence_tolerance) and it < P.dfsph_max_iterations:
        v = dfsph_apply(f, v, k, dt)
        kappa_v = kappa_v + k
        k, error = residual(v)
        it += 1
    return v, it, error, kappa_v


def dfsph_density_solve(f: DFSPHFactors, v: np.ndarray, P: Params, kappa: np.ndarray):
    """The density solve on the predicted velocities v, warm-started from kappa (p / rho^2). Returns
    (v, kappa, iterations, mean error); kappa_i gains the k_i applied (p_i = rho_i^2 kappa_i)."""
    dt, rho0 = P.time_step, P.rest_density
    kappa = np.where(f.rho + dt * dfsph_source(f, v) > rho0, 0.5 * kappa, 0.0)  # the warm start
    v = dfsph_apply(f, v, kappa, dt)

    def residual(vel):
        s = np.maximum(f.rho + dt * dfsph_source(f, vel) - rho0, 0.0)  # predicted compression only
        return s * f.alpha / dt**2, mean_error(s / rho0)

    k, error = residual(v)
    it = 0
    while (it < 2 or error > P.dfsph_density_tolerance) and it < P.dfsph_max_iterations:
        v = dfsph_apply(f, v, k, dt)
        kappa = kappa + k
        k, error = residual(v)
        it += 1
    return v, kappa, it, error


def dfsph_step(x: np.ndarray, v: np.ndarray, P: Params, kappa: np.ndarray | None = None,
               kappa_v: np.ndarray | None = None):
    """One DFSPH step (module docstring), warm-started from kappa and kappa_v (the last step's
    stats["kappa"], stats["kappa_v"]; None: 0). Returns (x_new, v_new, rho, p, stats): rho of the
    start of the step, p = rho^2 (kappa + kappa_v), stats a dict of density_iterations,
    density_error, divergence_iterations, divergence_error (0 and 0 without the divergence solve),
    wall_hits (as step()'s n_wall_hits), kappa and kappa_v."""
    x = np.array(x, dtype=np.float64)
    v = np.array(v, dtype=np.float64)
    dt = P.time_step
    f = dfsph_factors(x, P)
    div_it, div_error = 0, 0.0
    kappa_v = np.zeros(len(x)) if kappa_v is None else np.asarray(kappa_v, dtype=np.float64)
    if P.dfsph_divergence_free:
        v, div_it, div_error, kappa_v = dfsph_divergence_solve(f, v, P, kappa_v)
    a_np, u = _accelerations(x, v, f.rho, np.zeros(len(x)), P)
    v_star = v + (a_np - analytic_walls_held(x, f.rho, P)) * dt
    kappa = np.zeros(len(x)) if kappa is None else np.asarray(kappa, dtype=np.float64)
    v_star, kappa, dens_it, dens_error = dfsph_density_solve(f, v_star, P, kappa)
    x = x + (v_star + u) * dt
    x, v_star, hits = _collide(x, v_star, P)
    stats = {"density_iterations": dens_it, "density_error": dens_error,
             "divergence_iterations": div_it, "divergence_error": div_error, "wall_hits": hits, "kappa": kappa,
             "kappa_v": kappa_v}
    return x, v_star, f.rho, f.rho**2 * (kappa + kappa_v), stats


def brute_pairs(x: np.ndarray, h: float) -> set:
    """All pairs (i < j) with |x_i - x_j| < h, float64, O(N^2) (chunked)."""
    x = np.asarray(x, dtype=np.float64)
    out = set()
    n = len(x)
    for s in range(0, n, 512):
        d = x[s:s + 512, None, :] - x[None, :, :]
        r2 = np.einsum("ijk,ijk->ij", d, d)
        ii, jj = np.nonzero(r2 < h * h)
        ii = ii + s
        keep = ii < jj
        out.update(zip(ii[keep].tolist(), jj[keep].tolist()))
    return out
