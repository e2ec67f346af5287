"""The pymunk layer: one dynamic circle per robot, walls, and bulk velocity/position transfer.

Bodies are read and written all at once through :mod:`pymunk.batch` (numpy views over the batch
buffers), never one Python attribute access per body. The batch covers every body of the space in
its native iteration order, *including* ``space.static_body`` (an extra record); rows are mapped to
robots once, by ``BodyFields.BODY_ID``, and the order is checked not to change (no body is added or
removed after construction, and bodies never sleep).

Determinism: one thread (``Space(threaded=False)``), the default bounding-box-tree index, the
solver mode pinned to ``SolverMode.BASELINE``, a fixed insertion order. Same inputs give bitwise
identical trajectories on the same pymunk build.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as pb

from edlc.portable_math import sin_cos_array

__all__ = ["BodySpace", "sunflower"]

_POS = pb.BodyFields.POSITION
_VEL = pb.BodyFields.VELOCITY
_GOLDEN = math.pi * (3.0 - math.sqrt(5.0))


def sunflower(n: int, centre: np.ndarray, spacing: float, lo: float, hi: float) -> np.ndarray:
    """``n`` points of a Vogel spiral around ``centre``, nearest neighbours ~``spacing`` apart.

    Points outside the box ``[lo, hi]^2`` are skipped (the spiral goes on until ``n`` fit), so a
    crowd at a corner node stays inside the walls.
    """
    c = spacing / math.sqrt(math.pi) * 1.05
    out = np.empty((0, 2))
    k0 = 0
    while len(out) < n:
        k = np.arange(k0, k0 + 2 * n + 16, dtype=np.float64)
        r = c * np.sqrt(k + 0.5)
        sin, cos = sin_cos_array(k * _GOLDEN)
        pts = centre + np.stack([r * cos, r * sin], axis=1)
        inside = np.all((pts >= lo) & (pts <= hi), axis=1)
        out = np.concatenate([out, pts[inside]])
        k0 += k.size
    return out[:n]


class BodySpace:
    """A pymunk space of ``n`` equal robot circles inside a square of walls.

    Args:
        start: ``(n, 2)`` initial positions.
        radius: Robot radius.
        box: ``(lo, hi)``: the walls enclose ``[lo, hi]^2``.
        collisions: Robot-robot contacts (``False``: all robot shapes share one
            ``ShapeFilter`` group, which never collides with itself; walls still collide).
        iterations: Solver iterations per step.
    """

    def __init__(
        self,
        start: np.ndarray,
        radius: float,
        box: tuple[float, float],
        *,
        collisions: bool = True,
        iterations: int = 10,
    ) -> None:
        n = len(start)
        space = pymunk.Space(threaded=False)
        space.solver_mode = pymunk.SolverMode.BASELINE  # pinned: the default may become AUTO
        space.iterations = int(iterations)
        space.gravity = (0.0, 0.0)
        space.damping = 1.0  # velocities are set every step
        group = pymunk.ShapeFilter(group=1)
        bodies = []
        for x, y in np.asarray(start, np.float64).tolist():
            body = pymunk.Body(1.0, math.inf)  # no rotation: a robot steers, it does not roll
            body.position = (x, y)
            shape = pymunk.Circle(body, radius)
            shape.elasticity = 0.0
            shape.friction = 0.0
            if not collisions:
                shape.filter = group
            space.add(body, shape)
            bodies.append(body)
        lo, hi = box
        corners = [(lo, lo), (hi, lo), (hi, hi), (lo, hi)]
        for a, b in zip(corners, corners[1:] + corners[:1], strict=True):
            wall = pymunk.Segment(space.static_body, a, b, radius)
            wall.elasticity = 0.0
            wall.friction = 0.0
            space.add(wall)
        self.space = space
        self.n = n
        self._bodies = bodies  # keep the Python objects alive
        self._get = pb.Buffer()
        pb.get_space_bodies(space, pb.BodyFields.BODY_ID, self._get)
        ids = np.frombuffer(self._get.int_buf(), dtype=np.uintp).copy()
        self._ids = ids
        row = {int(i): r for r, i in enumerate(ids.tolist())}
        self.rows = np.array([row[b.id] for b in bodies], dtype=np.int64)
        self.identity = bool(np.array_equal(self.rows, np.arange(n)))
        self._vel = np.zeros((len(ids), 2), np.float64)  # one record per body, static included
        self._set = pb.Buffer()
        self._set.set_float_buf(self._vel)
        self.staged = self._vel.reshape(-1).view(np.complex128)
        """Complex view of the staged velocities, one entry per batch record."""

    def check_order(self) -> None:
        """Raise if the batch's body order changed since construction (it must not)."""
        self._get.clear()
        pb.get_space_bodies(self.space, pb.BodyFields.BODY_ID, self._get)
        ids = np.frombuffer(self._get.int_buf(), dtype=np.uintp)
        if not np.array_equal(ids, self._ids):
            raise RuntimeError("pymunk body iteration order changed")

    def positions(self) -> np.ndarray:
        """Robot positions as complex numbers ``x + iy`` (a fresh ``(n,)`` array)."""
        return self._fetch(_POS)

    def velocities(self) -> np.ndarray:
        """Robot velocities as complex numbers ``vx + i vy`` (a fresh ``(n,)`` array)."""
        return self._fetch(_VEL)

    def _fetch(self, fields: pb.BodyFields) -> np.ndarray:
        self._get.clear()
        pb.get_space_bodies(self.space, fields, self._get)
        rec = np.frombuffer(self._get.float_buf(), dtype=np.complex128)
        return rec[: self.n].copy() if self.identity else rec[self.rows]

    def stage(self, robots: np.ndarray, v: np.ndarray | complex) -> None:
        """Stage complex velocities ``v`` for ``robots`` (applied at the next :meth:`step`)."""
        self.staged[robots if self.identity else self.rows[robots]] = v

    def stop_all(self) -> None:
        """Zero every staged velocity."""
        self._vel.fill(0.0)

    def teleport(self, z: np.ndarray) -> None:
        """Move every robot to the complex positions ``z`` (velocities zeroed)."""
        rec = np.zeros((len(self._ids), 4))
        rows = self.rows
        rec[rows, 0], rec[rows, 1] = np.real(z), np.imag(z)
        buf = pb.Buffer()
        buf.set_float_buf(rec)
        pb.set_space_bodies(self.space, _POS | _VEL, buf)
        self._vel.fill(0.0)

    def step(self, dt: float) -> None:
        """Apply the staged velocities and advance the space by ``dt`` seconds."""
        pb.set_space_bodies(self.space, _VEL, self._set)
        self.space.step(dt)
