"""The processor's time-stamp counter, read from compiled code: how the DEM steps share out their wall time
among their parts (:mod:`fluidbed.dem.steps`) and how the pair loop balances its stripes between the threads
(:func:`fluidbed.dem.forces.pair_forces`)."""

from __future__ import annotations

import platform

from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["cycles", "HAS_COUNTER"]

HAS_COUNTER = platform.machine().lower() in ("x86_64", "amd64", "i386", "i686")
"""Whether :func:`cycles` reads a counter (x86); elsewhere it reads 0."""


@intrinsic
def cycles(typingctx):
    """The time-stamp counter (``llvm.readcyclecounter``, rdtsc) on x86; 0 on other processors, where the
    instruction may not be readable from user space. Ticks at a constant rate on processors with an
    invariant counter (``constant_tsc``): a measure of wall time, not of work."""

    def codegen(context, builder, signature, args):
        if not HAS_COUNTER:
            return ir.Constant(ir.IntType(64), 0)
        fn = builder.module.declare_intrinsic("llvm.readcyclecounter", fnty=ir.FunctionType(ir.IntType(64), []))
        return builder.call(fn, [])

    return types.int64(), codegen
