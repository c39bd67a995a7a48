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
      nearest face that is not on a wall, its velocity into that face times wall_damping (before the walls)
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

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

    def with_boundary(self, boundary, boxes=()) -> "Params":
        return dataclasses.replace(self, boundary=np.asarray(boundary, dtype=np.float64), boxes=tuple(boxes))

    @classmethod
    def of(cls, scene) -> "Params":
        return cls(**{f: getattr(scene, f) for f in cls.__dataclass_fields__ if f not in ("boundary", "boxes")})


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
    n = len(x)
    h, m = P.smoothing_radius, P.particle_mass
    rho = densities(x, P)
    if P.equation_of_state == "tait":
        p = P.rest_density * P.sound_speed**2 / 7.0 * ((rho / P.rest_density) ** 7 - 1.0)
    else:
        p = P.gas_constant * (rho - P.rest_density)
    if P.clamp_negative_pressure:
        p = np.maximum(p, 0.0)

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
    v = v + a * P.time_step
    x = x + (v + u) * P.time_step
    for lo, hi in P.boxes:
        for i in np.nonzero(np.all((x > lo) & (x < hi), axis=1))[0]:
            exits = [(x[i, a] - lo[a], a, False) for a in range(3) if not (P.walls and lo[a] <= P.box_min[a])]
            exits += [(hi[a] - x[i, a], a, True) for a in range(3) if not (P.walls and hi[a] >= P.box_max[a])]
            _, a, up = min(exits, key=lambda e: e[0])
            x[i, a] = hi[a] if up else lo[a]
            if (v[i, a] < 0) if up else (v[i, a] > 0):
                v[i, a] *= P.wall_damping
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
    return x, v, rho, p, hits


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
