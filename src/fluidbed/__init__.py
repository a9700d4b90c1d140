"""fluidbed: CFD-DEM simulation of gas-solid fluidized beds with the similarity law.

SI units throughout (m, kg, s, Pa).
"""

from ._numba_cache import use_numba_cache_dir

__version__ = "0.1.0"

use_numba_cache_dir()
