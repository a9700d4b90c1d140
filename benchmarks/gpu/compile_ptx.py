"""Compile every fluidbed CUDA kernel to PTX for an H100 (sm_90) without a GPU: a check that the
shared physics functions (and the CPU @njit functions they call) compile for the real CUDA target,
which numba's simulator (the CI tests) does not do.

    pip install -e ".[cuda]"; NUMBA_ENABLE_CUDASIM=0 python benchmarks/gpu/compile_ptx.py
"""
import numpy as np
import numba
from numba import cuda, types
import types as pytypes

import numba.cuda.dispatcher as disp
# device functions take the compute capability of the current device: there is none here
disp.get_current_device = lambda: pytypes.SimpleNamespace(compute_capability=(9, 0))
import fluidbed.cuda.dem as gdem
import fluidbed.cuda.coupling as gcpl

f2 = np.zeros((4, 3)); f1 = np.zeros(4); i1 = np.zeros(4, np.int64); i32 = np.zeros(4, np.int32)
b1 = np.zeros(6, np.bool_); f3 = np.zeros((4, 3, 3)); one = np.zeros(1); i1one = np.zeros(1, np.int64)
fl, it, bo = 1.0, 1, True
T = numba.typeof
def sig(*args):
    return tuple(types.float64 if isinstance(a, float) else types.int64 if isinstance(a, (int, np.integer)) and not isinstance(a, bool) else types.boolean if isinstance(a, bool) else T(a) for a in args)
kernels = {
 gdem._k_kick_drift: (f2, f2, f2, f2, f2, f1, f1, fl, fl, f2, one),
 gdem._k_kick: (f2, f2, f2, f2, f1, f1, fl),
 gdem._k_body_forces: (f1, f1, f2, f2, f2, f2),
 gdem._k_pair_forces: (f2, f2, f2, f1, f1, i32, i1, it, f2, f2, it, fl, fl, fl, fl, fl, fl, fl, fl, f2, f2),
 gdem._k_wall_forces: (f2, f2, f2, f1, f1, f2, f1, b1, f2, f1, it, fl, fl, fl, f3, f2, f2),
 gdem._k_cell_keys: (f2, i1, i1, f1, i1, i1),
 gdem._k_fill_cells: (i1, i1, i1, i32),
 gdem._k_sort_cells: (i1, i32),
 gdem._k_full_list: (f2, f1, fl, i1, i1, f1, i1, i32, it, i32, i1, i1one),
 gdem._k_carry_history: (i32, i1, it, f2, i32, i1, it, f2),
 gdem._k_worst_overlap: (f2, f1, i32, i1, it, f1, i1),
 gdem._k_invalid: (f2, f2, f1, i1),
 gcpl._k_gather: (f2, f2, fl, fl, fl, fl, bo, f1, bo, f1, f2, it),
 gcpl._k_scatter: (f2, it, f2, it, f2, fl, fl, fl, fl, f2),
 gcpl._k_particle_volume: (f1, f2),
 gcpl._k_column_sums: (f2, f1),
 gcpl._k_drag_coefficients: (it, f1, f2, f2, f1, fl, fl, fl, f1),
 gcpl._k_gas_forces: (f1, f2, f2, f2, fl, f2, f2),
}
for k, args in kernels.items():
    ptx, rettype = cuda.compile_ptx(k.py_func, sig(*args), cc=(9, 0))
    print(f"{k.py_func.__name__:24s} PTX {len(ptx):7d} chars, {ptx.count('call.uni')} calls")
