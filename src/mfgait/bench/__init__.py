"""Two-source benchmark problems and the benchmark runner (``mfgait bench``)."""

from mfgait.bench.problems import BUILTIN, Problem, dense_minimum, load_problem

__all__ = ["BUILTIN", "Problem", "dense_minimum", "load_problem"]
