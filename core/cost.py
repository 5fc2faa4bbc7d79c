"""What a surface will cost, said before the work, and a limit past which a run must be asked for.

The time and memory of one frame grow with the surface's vertex count: the exact geodesics (three
source sets) faster than linearly, fTetWild about linearly. The laws below are fitted to
``benchmarks/bench_size.py`` (the phantom from 3k to 86k vertices, whole `rvparc parcellate`, this
project's 2-core reference machine); they are estimates, good to about a factor of two.

Past :data:`LARGE_SURFACE_VERTICES` a run is refused unless it is allowed (``--allow-large`` on the
command line, :func:`size_policy` in Python); the message names the ways forward: the heat method,
remeshing coarser, or allowing it.
"""
from __future__ import annotations

import contextvars
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from .errors import SurfaceError

__all__ = ["LARGE_SURFACE_VERTICES", "LARGE_SURFACE_VERTICES_HEAT", "CostEstimate", "estimate_cost",
           "check_surface_size", "size_policy"]

LARGE_SURFACE_VERTICES = 60_000
"""Surfaces with more vertices are refused unless allowed (about 2 minutes and 1 GB a frame)."""
LARGE_SURFACE_VERTICES_HEAT = 200_000
"""The limit with the heat method (its time grows about linearly; fTetWild's memory sets this one)."""
SAY_ABOVE_S = 20.0
"""An estimate is said when one frame would take longer than this."""
_GEODESIC = (3.9, 1.45)
"""Exact geodesics: seconds for one frame at 10k vertices, and the exponent of the vertex count."""
_HEAT = (2.1, 1.0)
"""The heat method: the same."""
_MEMORY_MB = (80.0, 6.0)
"""Peak memory: a base (MB) and MB per 1000 vertices."""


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
    def law(constants):
        seconds, exponent = constants
        return seconds * (max(n_vertices, 1) / 10_000) ** exponent

    return CostEstimate(int(n_vertices), law(_GEODESIC), law(_HEAT), _MEMORY_MB[0] + _MEMORY_MB[1] * n_vertices / 1000)


@dataclass(frozen=True)
class _Policy:
    allow_large: bool = False
    say: Callable[[str], None] | None = None
    distances: str = "geodesic"


_POLICY: contextvars.ContextVar[_Policy | None] = contextvars.ContextVar("rv_parcellation_size_policy", default=None)


@contextmanager
def size_policy(allow_large: bool = False, say: Callable[[str], None] | None = None,
                distances: str = "geodesic") -> Iterator[None]:
    """Within this block: allow surfaces past the limit, say the estimate of long work through ``say``, and
    estimate for the ``distances`` method ('geodesic' or 'heat'; the heat method's limit is
    :data:`LARGE_SURFACE_VERTICES_HEAT`)."""
    token = _POLICY.set(_Policy(allow_large, say, distances))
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
            f"(rvparc remesh MESH --edge-mm 2), or {ways}add --allow-large to run it as it is")
    if (estimate.heat_s if heat else estimate.geodesic_s) > SAY_ABOVE_S and policy.say is not None:
        policy.say(f"{what}: {estimate.line()}")
    return estimate
