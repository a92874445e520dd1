"""The ground: a height field z = f(x, y) in the world frame, and ray intersection with it.

f = plane + a few long-wavelength cosines. The cosines are bounded by ``bumps`` and their slope by
a known constant, which turns ray intersection into a cheap bracketed root search: a ray can only
meet the ground where its height above the plane is within +-bumps (one linear solve gives that
bracket), the root is unique wherever the ray descends faster than the bumps can rise (steep rays:
safeguarded Newton at once), and only grazing far rays need a short march to find the first
crossing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

_MARCH_STEPS = 24  # samples along a grazing ray's bracket to find the first crossing
_NEWTON_STEPS = 30  # upper bound; Newton converges in 2-4 steps on almost every ray
_TOL = 1e-6  # metres: a ray stops iterating once its step is below this (noise is ~2 cm)


@dataclass(frozen=True)
class Heightfield:
    """z = c0 + sx*x + sy*y + sum_i a_i cos(kx_i*x + ky_i*y + phase_i)."""

    c0: float
    sx: float
    sy: float
    amp: np.ndarray  # (K,)
    kx: np.ndarray
    ky: np.ndarray
    phase: np.ndarray

    @staticmethod
    def random(rng: np.random.Generator, slope: float, bumps: float, z0: float,
               n_waves: int = 4) -> Heightfield:
        """A random field with grade ``slope``, bumps within +-``bumps`` and f(0, 0) = z0."""
        direction = rng.uniform(-np.pi, np.pi)
        sx, sy = slope * np.cos(direction), slope * np.sin(direction)
        weights = rng.uniform(0.5, 1.0, n_waves)
        amp = bumps * weights / weights.sum()
        wavelength = rng.uniform(12.0, 40.0, n_waves)
        theta = rng.uniform(-np.pi, np.pi, n_waves)
        k = 2.0 * np.pi / wavelength
        phase = rng.uniform(-np.pi, np.pi, n_waves)
        at_origin = float(np.sum(amp * np.cos(phase)))
        return Heightfield(z0 - at_origin, sx, sy, amp, k * np.cos(theta), k * np.sin(theta), phase)

    @staticmethod
    def flat(z0: float) -> Heightfield:
        e = np.zeros(0)
        return Heightfield(z0, 0.0, 0.0, e, e, e, e)

    @property
    def bound(self) -> float:
        """Largest |bump| anywhere."""
        return float(np.abs(self.amp).sum())

    @property
    def slope_bound(self) -> float:
        """Largest |gradient of the bumps| anywhere."""
        return float(np.sum(np.abs(self.amp) * np.hypot(self.kx, self.ky)))

    def height(self, x, y) -> np.ndarray:
        """Ground height under world points (x, y), any matching shapes."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        z = self.c0 + self.sx * x + self.sy * y
        if self.amp.size:
            arg = x[..., None] * self.kx + y[..., None] * self.ky + self.phase
            z = z + np.cos(arg) @ self.amp
        return z

    def intersect(self, origin: np.ndarray, dirs: np.ndarray, t_max: float) -> np.ndarray:
        """Distance along each unit ray (N, 3) from ``origin`` to its first ground hit, inf if none
        within ``t_max``. The origin must lie above the ground by more than ``bound``."""
        o = np.asarray(origin, dtype=np.float64)
        d = np.asarray(dirs, dtype=np.float64).reshape(-1, 3)
        out = np.full(d.shape[0], np.inf)
        A = self.bound
        # height of the ray above the plane part: r0 + t * r1
        r0 = o[2] - (self.c0 + self.sx * o[0] + self.sy * o[1])
        r1 = d[:, 2] - self.sx * d[:, 0] - self.sy * d[:, 1]
        with np.errstate(divide="ignore"):
            t_lo = np.maximum((r0 - A) / -r1, 0.0)
            t_hi = (r0 + A) / -r1
        cand = np.flatnonzero((r1 < 0) & (t_lo < t_max))
        if cand.size == 0:
            return out
        r1 = r1[cand]
        if self.amp.size == 0:
            t = r0 / -r1
            out[cand] = np.where(t <= t_max, t, np.inf)
            return out
        a, b = t_lo[cand], t_hi[cand]
        # along a ray each cosine's argument is linear in t: alpha + beta * t
        alpha = self.kx * o[0] + self.ky * o[1] + self.phase  # (K,)
        beta = d[cand, 0:1] * self.kx + d[cand, 1:2] * self.ky  # (n, K)

        def g(t, rows):
            """Height of the ray above the ground at distance t (rows: subset of the rays)."""
            return r0 + t * r1[rows] - np.cos(alpha + beta[rows] * t[:, None]) @ self.amp

        keep = np.ones(cand.size, dtype=bool)
        # grazing rays: the bumps may rise faster than the ray descends, so several crossings
        # are possible; march to the first one to get a bracket around it
        grazing = np.flatnonzero(-r1 < self.slope_bound)
        if grazing.size:
            ag = a[grazing]
            bg = np.minimum(b[grazing], t_max)
            prev = ag.copy()
            found = np.zeros(grazing.size, dtype=bool)
            new_a, new_b = ag.copy(), bg.copy()
            for s in np.linspace(0.0, 1.0, _MARCH_STEPS + 1)[1:]:
                t = ag + s * (bg - ag)
                hit = ~found & (g(t, grazing) <= 0)
                new_a[hit], new_b[hit] = prev[hit], t[hit]
                found |= hit
                prev = t
            a[grazing], b[grazing] = new_a, new_b
            keep[grazing[~found]] = False
        # safeguarded Newton inside the bracket [a, b] (g(a) >= 0 >= g(b)); converged rays leave
        # the working set, which shrinks fast (2-4 steps for almost every ray)
        t = np.clip(r0 / -r1, a, b)
        idx = np.flatnonzero(keep)
        ta, aa, bb, be, rr = t[idx], a[idx], b[idx], beta[idx], r1[idx]
        for _ in range(_NEWTON_STEPS):
            arg = alpha + be * ta[:, None]
            gv = r0 + ta * rr - np.cos(arg) @ self.amp
            dg = rr + (np.sin(arg) * be) @ self.amp
            above = gv > 0  # the root lies beyond ta
            aa = np.where(above, ta, aa)
            bb = np.where(above, bb, ta)
            with np.errstate(divide="ignore", invalid="ignore"):
                nt = ta - gv / dg
            nt = np.where((nt >= aa) & (nt <= bb), nt, 0.5 * (aa + bb))
            done = np.abs(nt - ta) <= _TOL
            t[idx[done]] = nt[done]
            if done.all():
                break
            go = ~done
            idx, ta, aa, bb, be, rr = idx[go], nt[go], aa[go], bb[go], be[go], rr[go]
        else:
            t[idx] = ta
        t = np.where(keep & (t <= t_max), t, np.inf)
        out[cand] = t
        return out
