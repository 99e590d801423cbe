"""The report's numba kernels, compiled ahead (the DDE and the compiled discretized loop).

On a cold numba cache (a fresh clone, an edited kernel) the first compile takes tens of
seconds; the analysis node runs `python` + PRECOMPILE_COMMAND in a low-priority process
at the start of a run, so the kernels are in the cache by the time the report needs them.
"""

PRECOMPILE_COMMAND = ('-c', 'from skyhook_analysis.numerics.compiled import precompile; precompile()')


def precompile() -> None:
    """Compile both kernels, or load them from numba's cache, on tiny cases."""
    from skyhook_analysis.numerics import dde, discrete_loop
    dde.precompile()
    discrete_loop.precompile()
