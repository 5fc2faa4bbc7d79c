"""What a surface will cost, said before the work, and a limit past which a run must be asked for.

The time and memory of one frame grow with the surface's vertex count: the exact geodesics (three
source sets) faster than linearly, fTetWild about linearly. The laws below are fitted to
``benchmarks/bench_size.py`` (the phantom from 10k to 86k vertices, whole `rvparc parcellate`, this
project's 2-core reference machine); they are estimates, good to about a factor of two. Exact geodesics
grow about as the 1.85th power of the vertex count, so the limit is where one frame takes about a minute
and 600 MB.

Past :data:`LARGE_SURFACE_VERTICES` a run is refused unless it is allowed (``--allow-large`` on the
command line, :func:`size_policy` in Python); the message names the ways forward: the heat method,
remeshing coarser, or allowing it.
"""
from __future__ import annotations

import contextvars
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from ..errors import SurfaceError

__all__ = ["LARGE_SURFACE_VERTICES", "LARGE_SURFACE_VERTICES_HEAT", "CostEstimate", "estimate_cost",
           "check_surface_size", "size_policy"]

LARGE_SURFACE_VERTICES = 60_000
"""Surfaces with more vertices are refused unless allowed (about 55 s and 600 MB a frame at the limit)."""
LARGE_SURFACE_VERTICES_HEAT = 100_000
"""The limit with the heat method (about 60 s and 600 MB a frame there: 54 s and 507 MB measured at 92k)."""
SAY_ABOVE_S = 20.0
"""An estimate is said when one frame would take longer than this."""
_START_S = 2.0
"""Seconds of a process before the surface's size matters (imports, reading, writing)."""
_GEODESIC = (25.0, 1.85)
"""Exact geodesics: seconds for one frame at 40k vertices past the start, and the exponent of the vertex
count (measured 3.7 s at 10k, 27 s at 40k, 111 s at 86k vertices)."""
_HEAT = (9.3, 1.9)
"""The heat method: the same (measured 2.1 s at 10k, 11.3 s at 40k, 54 s at 92k vertices: fTetWild and
the harmonic solves grow faster than linearly too)."""
_MEMORY_MB = (100.0, 286.0, 1.4)
"""Peak memory with exact geodesics: a base (MB), then MB at 40k vertices and the exponent (measured 123 MB at
10k, 386 MB at 40k, 956 MB at 86k; the heat method takes about 60% of it)."""


@dataclass(frozen=True)
class CostEstimate:
    """About what one frame of a surface costs.

    Attributes
    ----------
    vertices : int
    geodesic_s, heat_s : float
        Seconds for one frame, whole process, with exact geodesics and with the heat method.
    memory_mb : float
        Peak resident memory (MB).
    """

    vertices: int
    geodesic_s: float
    heat_s: float
    memory_mb: float

    def line(self) -> str:
        """One line for the user."""
        return (f"{self.vertices} vertices: about {self.geodesic_s:.0f} s a frame with exact geodesics "
                f"({self.heat_s:.0f} s with --distances heat) and {self.memory_mb:.0f} MB")


def estimate_cost(n_vertices: int) -> CostEstimate:
    """The estimate for a surface of ``n_vertices`` vertices (module docstring)."""
    size = max(n_vertices, 1) / 40_000

    def law(constants):
        seconds, exponent = constants
        return _START_S + seconds * size ** exponent

    base, at_40k, exponent = _MEMORY_MB
    return CostEstimate(int(n_vertices), law(_GEODESIC), law(_HEAT), base + at_40k * size ** exponent)


@dataclass(frozen=True)
class _Policy:
    allow_large: bool = False
    say: Callable[[str], None] | None = None
    distances: str = "geodesic"
    how_to_allow: str = "add --allow-large"


_POLICY: contextvars.ContextVar[_Policy | None] = contextvars.ContextVar("rv_parcellation_size_policy", default=None)


@contextmanager
def size_policy(allow_large: bool = False, say: Callable[[str], None] | None = None,
                distances: str = "geodesic", how_to_allow: str = "add --allow-large") -> Iterator[None]:
    """Within this block: allow surfaces past the limit, say the estimate of long work through ``say``, and
    estimate for the ``distances`` method ('geodesic' or 'heat'; the heat method's limit is
    :data:`LARGE_SURFACE_VERTICES_HEAT`); a refusal tells the user ``how_to_allow`` (the command line's
    flag, or where Blender's preference is)."""
    token = _POLICY.set(_Policy(allow_large, say, distances, how_to_allow))
    try:
        yield
    finally:
        _POLICY.reset(token)


def large_allowed() -> bool:
    """Whether the current :func:`size_policy` allows surfaces past the limit (for worker processes)."""
    return (_POLICY.get() or _Policy()).allow_large


def allow_large_here(allow: bool) -> None:
    """Set the policy of this process's current context for good (a worker process's start)."""
    _POLICY.set(_Policy(allow_large=allow))


def check_surface_size(n_vertices: int, what: str = "the surface") -> CostEstimate:
    """Refuse a surface past the limit unless allowed; say the estimate of long work; the estimate.

    Raises
    ------
    SurfaceError
        More than :data:`LARGE_SURFACE_VERTICES` vertices, not allowed.
    """
    estimate = estimate_cost(n_vertices)
    policy = _POLICY.get() or _Policy()
    heat = policy.distances == "heat"
    limit = LARGE_SURFACE_VERTICES_HEAT if heat else LARGE_SURFACE_VERTICES
    if n_vertices > limit and not policy.allow_large:
        ways = "" if heat else f"use --distances heat (up to {LARGE_SURFACE_VERTICES_HEAT} vertices), or "
        raise SurfaceError(
            f"{what} has {estimate.line()}, past the {limit}-vertex limit: remesh it coarser "
            f"(rvparc remesh MESH --edge-mm 2), or {ways}{policy.how_to_allow} to run it as it is")
    if (estimate.heat_s if heat else estimate.geodesic_s) > SAY_ABOVE_S and policy.say is not None:
        policy.say(f"{what}: {estimate.line()}")
    return estimate
