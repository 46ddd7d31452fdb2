"""One Q-learning update of a Q-table row and the row's greedy summary, as one vector operation.

:func:`update_row` is the inner step of :func:`core.safety.qlearning._learn` (Eq 15): it sets
``q[s, a] = old + alpha * (target - old)`` and returns, for the updated row, the maximum over the 8
actions, the first action holding it, and whether any value equals the running maximum of the
values before it (a *tie*, where the greedy choice has to draw from the generator). It is a numba
intrinsic written in LLVM IR: the row (8 doubles) is loaded once as a vector *before* the store,
the new value is inserted into the register, and the maximum and the tie test are a 3-step prefix
maximum over the lanes. The plain loop (store, then reload and scan the row element by element)
gives the same values; this form avoids reloading a row just written (a wide load the processor
cannot forward from the narrower store) and some 50 scalar instructions per learning step: on the
learning runs of the 10 paper maps, 20 ns per step became 15 ns. ``tests/test_qlearning.py``
checks it against the plain loop on random rows, ties included; the repairs stay the same bit for
bit.

Semantics, the plain loop's: ``max`` is the maximum (the plain loop keeps the first maximal entry,
this one may keep a later equal one: the same number, only a zero's sign could differ);
``argmax`` is the first index
whose value equals the maximum, which is the plain loop's choice whenever ``tie`` is False (then
the maximum is unique); ``tie`` is ``any(row[b] == max(row[:b]) for b in 1..7)``.
"""

from __future__ import annotations

from typing import Any

from llvmlite import ir
from numba import types
from numba.core.extending import intrinsic

__all__ = ["update_row"]


def _update_row(typingctx, q, s, a, alpha, target):
    """``q[s, a] += alpha * (target - q[s, a])``; returns ``(max, argmax, tie)`` of row ``s`` after it.

    ``q`` is a C-contiguous ``(n, 8)`` float64 array; ``s`` and ``a`` are integers (``0 <= a < 8``,
    not checked, as in the plain loop with bounds checks off); ``alpha`` and ``target`` floats."""
    if not (isinstance(q, types.Array) and q.ndim == 2 and q.dtype == types.float64 and q.layout == "C"):
        return None
    sig = types.Tuple((types.float64, types.int64, types.boolean))(q, s, a, alpha, target)

    def codegen(context, builder, signature, args):
        q_ty, s_ty, a_ty, alpha_ty, target_ty = signature.args
        ary = context.make_array(q_ty)(context, builder, args[0])
        row = context.cast(builder, args[1], s_ty, types.intp)
        col = context.cast(builder, args[2], a_ty, types.intp)
        al = context.cast(builder, args[3], alpha_ty, types.float64)
        tg = context.cast(builder, args[4], target_ty, types.float64)
        f64 = ir.DoubleType()
        v8 = ir.VectorType(f64, 8)
        i32 = ir.IntType(32)
        i8 = ir.IntType(8)
        base = builder.gep(ary.data, [builder.mul(row, ir.Constant(row.type, 8))])
        v = builder.load(builder.bitcast(base, v8.as_pointer()), align=8)
        lane = builder.trunc(col, i32)
        old = builder.extract_element(v, lane)
        new = builder.fadd(old, builder.fmul(al, builder.fsub(tg, old)))  # Eq 15, same operations
        builder.store(new, builder.gep(base, [col]))
        v = builder.insert_element(v, new, lane)

        ninf = ir.Constant(v8, [float("-inf")] * 8)

        def shift(x, k):  # lane i <- lane i - k, -inf shifted in
            return builder.shuffle_vector(x, ninf, ir.Constant(ir.VectorType(i32, 8), [i - k if i >= k else 8 for i in range(8)]))

        pre = v  # inclusive prefix maximum
        for k in (1, 2, 4):
            sh = shift(pre, k)
            pre = builder.select(builder.fcmp_ordered(">", sh, pre), sh, pre)
        before = shift(pre, 1)  # maximum of the lanes before each lane (-inf for lane 0)
        tie = builder.icmp_unsigned("!=", builder.bitcast(builder.fcmp_ordered("==", v, before), i8), ir.Constant(i8, 0))
        best = builder.extract_element(pre, ir.Constant(i32, 7))
        splat = builder.shuffle_vector(builder.insert_element(ir.Constant(v8, ir.Undefined), best, ir.Constant(i32, 0)),
                                       ir.Constant(v8, ir.Undefined), ir.Constant(ir.VectorType(i32, 8), [0] * 8))
        hits = builder.bitcast(builder.fcmp_ordered("==", v, splat), i8)
        cttz = builder.module.declare_intrinsic("llvm.cttz", [i8], fnty=ir.FunctionType(i8, [i8, ir.IntType(1)]))
        first = builder.zext(builder.call(cttz, [hits, ir.Constant(ir.IntType(1), 0)]), ir.IntType(64))
        return context.make_tuple(builder, signature.return_type, [best, first, tie])

    return sig, codegen


update_row: Any = intrinsic(_update_row)
"""``update_row(q, s, a, alpha, target) -> (max, argmax, tie)``, callable from numba code only."""
