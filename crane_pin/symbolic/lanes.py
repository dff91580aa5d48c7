"""A CasADi SX function mapped over ``N`` columns, compiled to C that evaluates four columns at
once in the lanes of a vector register.

``f.map(N)`` compiled by CasADi's code generator evaluates ``f`` once per column: straight-line
scalar code, each of its instructions a scalar load, operation and store. The columns of a map
are independent and run the same instructions, so :func:`lane_map_source` writes ``f``'s
algorithm (its SX instructions, :meth:`casadi.Function.instruction_id` and friends) once over
GCC's 4-wide vector type: every arithmetic instruction then serves four columns (AVX2 registers,
``-mavx2``; on a CPU without them GCC splits the vectors and nothing is gained). Inputs are
gathered from four columns into the lanes and outputs scattered back; the last group of a map
whose ``N`` is not a multiple of four repeats a column in its unused lanes and writes only the
used ones.

Values: addition, subtraction, multiplication, division and the square root are IEEE operations
in every lane, as in the scalar code, and the instruction order and operands are the same, so
the compiler's contraction of products and sums into fused multiply-adds (``-mfma``) takes the
same choices on the same expressions. Every other operation (``sin``, ``cos``, ``tanh``,
``pow``, ...; ``fmin`` and ``fmax`` are done in registers as glibc's x86-64 ones do them) calls
the C library's scalar function lane by lane, so its value is the
scalar code's bit for bit; or, with ``vector_math=True``, glibc's vector math library (libmvec)
does ``sin``, ``cos``, ``tanh``, ``exp``, ``pow`` and the like four lanes per call, within a few
units in the last place (its documented accuracy) and several times faster. The test
(``tests/test_symbolic_lanes.py``) compares the result with CasADi's compiled map and its
virtual machine.

Measured on the shipyard gantry NMPC's stage linearisation, 40 stages of 8282 SX instructions
(random states, load 5.6): 0.41M instructions per call in CasADi's compiled map, 0.16M in lanes
moving one number at a time, 0.12M moving four (callgrind), beside ~0.05M in the C library's
``sin``, ``cos`` and ``tanh`` lane by lane or 0.02M in the vector math library; 241 us CPU per
call in CasADi's map, 134 us in lanes with the scalar functions, 81 us with the vector ones.
gcc compiles it in about the time it takes for CasADi's map (5.0-5.6 s against 5.3-6.1 s user
time).
"""

from __future__ import annotations

import functools
import math
import os

import casadi as ca

from crane_pin.exceptions import SymbolicError
from crane_pin.symbolic.codegen import compile_source, external

#: Added to the caller's flags: the square root stays one instruction per lane
#: (``-fno-math-errno``: the C library's functions return the same values either way), and
#: every symbol must resolve when the library is linked (``-z defs``), so a missing function
#: is a compile error, not a crash at the first call of a lazily loaded library.
_LINK = ("-fno-math-errno", "-Wl,-z,defs")

#: Lanes pay where a column's work outweighs moving its numbers in and out: each input and output
#: number costs a gather or scatter of four scalars, an operation a quarter of one. The shipyard
#: gantry's stage linearisation (8282 SX instructions for 100 numbers) runs 2.6x fewer
#: instructions in lanes; its stage QP blocks (~2k for 514 numbers) ran 2.6x more.
LANE_MIN_INSTRUCTIONS_PER_NUMBER = 8

_OP = {getattr(ca, name): name[3:] for name in dir(ca) if name.startswith("OP_")}

#: Binary operations written as C operators on the vectors (IEEE in every lane).
_ARITHMETIC = {"ADD": "+", "SUB": "-", "MUL": "*", "DIV": "/"}
#: Comparisons: the vector comparison's all-ones mask turned into 1.0 (0.0 where false).
_COMPARE = {"LT": "<", "LE": "<=", "EQ": "==", "NE": "!="}
#: One-argument operations of the C library, called lane by lane (the scalar code's values).
_LIBM_UNARY = {"SIN": "sin", "COS": "cos", "TAN": "tan", "ASIN": "asin", "ACOS": "acos",
               "ATAN": "atan", "SINH": "sinh", "COSH": "cosh", "TANH": "tanh",
               "ASINH": "asinh", "ACOSH": "acosh", "ATANH": "atanh", "EXP": "exp",
               "LOG": "log", "EXPM1": "expm1", "LOG1P": "log1p", "ERF": "erf",
               "FLOOR": "floor", "CEIL": "ceil", "FABS": "fabs", "SQRT": "sqrt"}
#: Two-argument ones, likewise (CasADi's ``pow`` is C's for both of its power operations).
_LIBM_BINARY = {"POW": "pow", "CONSTPOW": "pow", "ATAN2": "atan2", "FMOD": "fmod",
                "HYPOT": "hypot", "COPYSIGN": "copysign"}

#: glibc's vector math library (libmvec, AVX2 variants: four lanes per call), for
#: ``vector_math=True``: within a few units in the last place of the scalar functions.
_VECTOR_MATH = {"SIN": "_ZGVdN4v_sin", "COS": "_ZGVdN4v_cos", "TAN": "_ZGVdN4v_tan",
                "ASIN": "_ZGVdN4v_asin", "ACOS": "_ZGVdN4v_acos", "ATAN": "_ZGVdN4v_atan",
                "SINH": "_ZGVdN4v_sinh", "COSH": "_ZGVdN4v_cosh", "TANH": "_ZGVdN4v_tanh",
                "EXP": "_ZGVdN4v_exp", "LOG": "_ZGVdN4v_log", "EXPM1": "_ZGVdN4v_expm1",
                "LOG1P": "_ZGVdN4v_log1p", "ERF": "_ZGVdN4v_erf", "ATAN2": "_ZGVdN4vv_atan2",
                "POW": "_ZGVdN4vv_pow", "CONSTPOW": "_ZGVdN4vv_pow", "HYPOT": "_ZGVdN4vv_hypot"}

_PRELUDE = r"""#include <math.h>
#ifndef casadi_int
#define casadi_int long long int
#endif
typedef double v4d __attribute__((vector_size(32)));
typedef long long v4l __attribute__((vector_size(32)));
#define EXPORT __attribute__((visibility("default")))
/* 1.0 where the lane's mask is set, else 0.0 (CasADi's value of a true comparison) */
#define TRUTH(m) ((v4d)((v4l)(m) & (v4l)ONE))
#define LANE1(fn, a) ({ v4d r_; int l_; for (l_ = 0; l_ < 4; l_++) r_[l_] = fn((a)[l_]); r_; })
#define LANE2(fn, a, b) \
    ({ v4d r_; int l_; for (l_ = 0; l_ < 4; l_++) r_[l_] = fn((a)[l_], (b)[l_]); r_; })
static const v4d ONE = {1.0, 1.0, 1.0, 1.0}, ZERO = {0.0, 0.0, 0.0, 0.0};
#define PICK(m, a, b) ((v4d)(((v4l)(m) & (v4l)(a)) | (~(v4l)(m) & (v4l)(b))))
/* glibc's x86-64 fmin and fmax (minsd / maxsd: a < b ? a : b, so fmin(-0, +0) is +0; a NaN
   argument gives the other one): the same values in every lane, without a call per lane */
static inline __attribute__((unused)) v4d fmin4(v4d a, v4d b)
{
    const v4d r = PICK(a < b, a, b);
    return PICK(b != b, a, PICK(a != a, b, r));
}
static inline __attribute__((unused)) v4d fmax4(v4d a, v4d b)
{
    const v4d r = PICK(a > b, a, b);
    return PICK(b != b, a, PICK(a != a, b, r));
}
static __attribute__((unused)) double sign_(double x) { return x < 0 ? -1.0 : (x > 0 ? 1.0 : x); }
"""

#: Moving numbers between the columns and the lanes four at a time: four loads of four
#: consecutive numbers of a column each, transposed in registers (a lane's four numbers become
#: four vectors' lane), and back the same way: 4 loads, 8 shuffles and 4 stores where one
#: number at a time took 16 inserts or extracts and 16 scalar loads or stores.
_MOVES = r"""#include <string.h>
static inline v4d load4(const double *p) { v4d v; memcpy(&v, p, sizeof v); return v; }
static inline void store4(double *p, v4d v) { memcpy(p, &v, sizeof v); }
static inline void transpose4(v4d *o, v4d r0, v4d r1, v4d r2, v4d r3)
{
    const v4l lo = {0, 4, 2, 6}, hi = {1, 5, 3, 7}, first = {0, 1, 4, 5}, last = {2, 3, 6, 7};
    const v4d t0 = __builtin_shuffle(r0, r1, lo), t1 = __builtin_shuffle(r0, r1, hi);
    const v4d t2 = __builtin_shuffle(r2, r3, lo), t3 = __builtin_shuffle(r2, r3, hi);
    o[0] = __builtin_shuffle(t0, t2, first); o[1] = __builtin_shuffle(t1, t3, first);
    o[2] = __builtin_shuffle(t0, t2, last); o[3] = __builtin_shuffle(t1, t3, last);
}
/* x[j] lane l = p[j + c[l] s], j < n */
static inline void gather(v4d *x, const double *p, casadi_int s, const casadi_int *c, int n)
{
    int j = 0;
    for (; j + 4 <= n; j += 4)
        transpose4(x + j, load4(p + j + c[0] * s), load4(p + j + c[1] * s),
                   load4(p + j + c[2] * s), load4(p + j + c[3] * s));
    for (; j < n; j++) x[j] = (v4d){p[j + c[0] * s], p[j + c[1] * s], p[j + c[2] * s],
                                    p[j + c[3] * s]};
}
/* p[j + c[l] s] = x[j] lane l, j < n, l < used */
static inline void scatter(double *p, casadi_int s, const casadi_int *c, int used, const v4d *x,
                           int n)
{
    int j = 0, l;
    for (; j + 4 <= n; j += 4) {
        v4d o[4];
        transpose4(o, x[j], x[j + 1], x[j + 2], x[j + 3]);
        for (l = 0; l < used; l++) store4(p + j + c[l] * s, o[l]);
    }
    for (; j < n; j++)
        for (l = 0; l < used; l++) p[j + c[l] * s] = x[j][l];
}
"""


@functools.cache
def vector_math_available(flags: tuple[str, ...]) -> bool:
    """Whether a library compiled with ``flags`` links every function of glibc's vector math
    library that a lane map may call (a tiny source naming them all, linked with every symbol
    resolved, compiled once and cached: on a system without libmvec, or with an older one
    that lacks some of them, e.g. ``tanh`` before glibc 2.35, the first call costs one failed
    compile of it, not one of a whole stage). False without ``-mavx2`` in ``flags``: the
    AVX2 variants take their arguments in 256-bit registers."""
    if "-mavx2" not in flags:
        return False
    names = sorted(set(_VECTOR_MATH.values()))
    source = "\n".join(
        ["typedef double v4d __attribute__((vector_size(32)));",
         *(f"extern v4d {fn}({_vector_args(fn)});" for fn in names),
         "v4d lanes_probe(v4d x)", "{", "    v4d s = x;",
         *(f"    s += {fn}({', '.join(['x'] * _vector_args(fn).count('v4d'))});"
           for fn in names),
         "    return s;", "}", ""])
    try:
        compile_source("lanes_probe", source, flags=(*flags, *_LINK), libraries=("mvec",))
    except SymbolicError:
        return False
    return True


def _vector_args(fn: str) -> str:
    """The C parameter list of a libmvec function (``_ZGVdN4vv_`` takes two vectors)."""
    return "v4d, v4d" if "N4vv_" in fn else "v4d"


def lanes_pay(f: ca.Function) -> bool:
    """Whether ``f``'s instructions are at least :data:`LANE_MIN_INSTRUCTIONS_PER_NUMBER` per
    number of its inputs and outputs (then a lane map of it runs fewer instructions than
    CasADi's map)."""
    numbers = sum(f.nnz_in(i) for i in range(f.n_in())) + sum(
        f.nnz_out(i) for i in range(f.n_out()))
    return f.n_instructions() >= LANE_MIN_INSTRUCTIONS_PER_NUMBER * max(numbers, 1)


def _constant(value: float) -> str:
    """A C expression of exactly ``value`` (hexadecimal floats are exact)."""
    if math.isnan(value):
        return "NAN"
    if math.isinf(value):
        return "INFINITY" if value > 0 else "-INFINITY"
    return float(value).hex()


def _expression(op: str, a: list[str], f: ca.Function, k: int, vector_math: bool) -> str:
    """The C expression of instruction ``k`` (operation ``op``) on the vectors ``a``."""
    if vector_math and op in _VECTOR_MATH:
        return f"{_VECTOR_MATH[op]}({', '.join(a)})"
    if op in _ARITHMETIC:
        return f"{a[0]} {_ARITHMETIC[op]} {a[1]}"
    if op in _COMPARE:
        return f"TRUTH({a[0]} {_COMPARE[op]} {a[1]})"
    if op in _LIBM_UNARY:
        return f"LANE1({_LIBM_UNARY[op]}, {a[0]})"
    if op in _LIBM_BINARY:
        return f"LANE2({_LIBM_BINARY[op]}, {a[0]}, {a[1]})"
    simple = {
        "ASSIGN": "{0}", "NEG": "-{0}", "TWICE": "{0} + {0}", "SQ": "{0} * {0}",
        "INV": "ONE / {0}", "NOT": "TRUTH({0} == ZERO)", "SIGN": "LANE1(sign_, {0})",
        "FMIN": "fmin4({0}, {1})", "FMAX": "fmax4({0}, {1})",
        # CasADi's if_else_zero(c, x) is c ? x : 0 (c is true where it is not 0, NaN too)
        "IF_ELSE_ZERO": "(v4d)((v4l){1} & (v4l)({0} != ZERO))",
        "AND": "TRUTH(({0} != ZERO) & ({1} != ZERO))",
        "OR": "TRUTH(({0} != ZERO) | ({1} != ZERO))",
    }
    if op in simple:
        return simple[op].format(*a)
    raise SymbolicError(f"lane-parallel code of '{f.name()}': instruction {k} is the operation "
                        f"{op}, which has no lane form here")


def _check_mappable(f: ca.Function) -> None:
    if not f.is_a("SXFunction"):
        raise SymbolicError(f"lane-parallel code needs an SX function, '{f.name()}' is "
                            f"{f.class_name()}")
    for kind, n, sparsity in (("input", f.n_in(), f.sparsity_in),
                              ("output", f.n_out(), f.sparsity_out)):
        for i in range(n):
            sp = sparsity(i)
            if not (sp.is_dense() and sp.size2() == 1):
                raise SymbolicError(f"lane-parallel code of '{f.name()}': {kind} {i} must be a "
                                    f"dense column, is {sp.size1()}x{sp.size2()} with "
                                    f"{sp.nnz()} nonzeros")


def lane_map_source(f: ca.Function, N: int, name: str, vector_math: bool = False) -> str:
    """C source of ``name``, a CasADi external function equal to ``f.map(N)`` that evaluates four
    columns per pass (module docstring).

    Parameters
    ----------
    f
        SX function whose inputs and outputs are dense column vectors.
    N
        Number of columns [-], >= 1.
    name
        The external function's symbol (``casadi.external(name, library)``).

    Raises
    ------
    SymbolicError
        If ``f`` is not an SX function of dense columns, or uses an operation without a lane
        form.
    """
    _check_mappable(f)
    if int(N) != N or N < 1:
        raise SymbolicError(f"lane-parallel map of '{f.name()}': N must be an integer >= 1, "
                            f"got {N!r}")
    n_in = [f.nnz_in(i) for i in range(f.n_in())]
    n_out = [f.nnz_out(i) for i in range(f.n_out())]
    body: list[str] = []
    written = [set(range(n)) for n in n_out]  # left: the outputs no instruction writes
    for k in range(f.n_instructions()):
        op = _OP.get(f.instruction_id(k), str(f.instruction_id(k)))
        inp, out = f.instruction_input(k), f.instruction_output(k)
        if op == "INPUT":
            i, nz = inp
            body.append(f"a{out[0]} = x{i}[{nz}];")
        elif op == "OUTPUT":
            o, nz = out
            written[o].discard(nz)
            body.append(f"y{o}[{nz}] = a{inp[0]};")
        elif op == "CONST":
            c = _constant(f.instruction_constant(k))
            body.append(f"a{out[0]} = (v4d){{{c}, {c}, {c}, {c}}};")
        else:
            body.append(f"a{out[0]} = "
                        f"{_expression(op, [f'a{j}' for j in inp], f, k, vector_math)};")
    width = max(n_in + [1])
    locals_ = ", ".join(f"a{j}" for j in range(max(f.sz_w(), 1)))
    # the pass's numbers as vectors over the lanes: x (inputs), y (outputs), zeros where no
    # instruction writes an output
    arrays = [f"v4d x{i}[{max(n, 1)}];" for i, n in enumerate(n_in)] + [
        f"v4d y{o}[{max(n, 1)}];" for o, n in enumerate(n_out)]
    loads = [f"gather(x{i}, in[{i}], si[{i}], c, {n});" for i, n in enumerate(n_in) if n]
    zeros = [f"y{o}[{nz}] = ZERO;" for o, left in enumerate(written) for nz in sorted(left)]
    stores = [f"if (res[{o}]) scatter(res[{o}], {n}, c, used, y{o}, {n});"
              for o, n in enumerate(n_out) if n]

    def table(values: list[int]) -> str:
        return ", ".join(str(v) for v in values) or "0"

    def sparsity(counts: list[int], tag: str) -> str:
        rows = "\n".join(f"static const casadi_int {tag}{i}[3] = {{{n}, {N}, 1}};"
                         for i, n in enumerate(counts))
        cases = " ".join(f"case {i}: return {tag}{i};" for i in range(len(counts)))
        return rows + (f"\nEXPORT const casadi_int *{name}_sparsity_{tag}(casadi_int i)"
                       f" {{ switch (i) {{ {cases} default: return 0; }} }}")

    def names(kind: str, n: int, of) -> str:
        cases = " ".join(f'case {i}: return "{of(i)}";' for i in range(n))
        return (f"EXPORT const char *{name}_name_{kind}(casadi_int i)"
                f" {{ switch (i) {{ {cases} default: return 0; }} }}")

    return "\n".join([
        f"/* {name}: {f.name()} mapped over {N} columns, four columns per pass */",
        _PRELUDE,
        *(f"extern v4d {fn}({_vector_args(fn)});"
          for fn in sorted(set(_VECTOR_MATH.values())) if vector_math),
        f"static const int N_IN[] = {{{table(n_in)}}};",
        f"static const double NOTHING[{width}];",
        _MOVES,
        "/* lane l of the vectors holds column c[l]; the first `used` lanes are written back */",
        "static void pass(const double **in, const casadi_int *si, double **res,",
        "                 const casadi_int *c, int used)",
        "{",
        f"    v4d {locals_};",
        *("    " + line for line in arrays + loads + zeros + body + stores),
        "}",
        f"EXPORT int {name}(const double **arg, double **res, casadi_int *iw, double *w, int mem)",
        "{",
        f"    const double *in[{max(len(n_in), 1)}];",
        f"    casadi_int si[{max(len(n_in), 1)}], c[4], k;",
        "    int i, l;",
        "    (void)iw; (void)w; (void)mem;",
        f"    for (i = 0; i < {len(n_in)}; i++) {{ /* an absent input is zero */",
        "        in[i] = arg[i] ? arg[i] : NOTHING;",
        "        si[i] = arg[i] ? N_IN[i] : 0;",
        "    }",
        f"    for (k = 0; k < {N}; k += 4) {{",
        f"        const int used = {N} - k < 4 ? (int)({N} - k) : 4;",
        "        for (l = 0; l < 4; l++) c[l] = k + (l < used ? l : 0);",
        "        pass(in, si, res, c, used);",
        "    }",
        "    return 0;",
        "}",
        sparsity(n_in, "in"),
        sparsity(n_out, "out"),
        names("in", len(n_in), f.name_in),
        names("out", len(n_out), f.name_out),
        f"EXPORT casadi_int {name}_n_in(void) {{ return {len(n_in)}; }}",
        f"EXPORT casadi_int {name}_n_out(void) {{ return {len(n_out)}; }}",
        f"EXPORT int {name}_work(casadi_int *sz_arg, casadi_int *sz_res, casadi_int *sz_iw, "
        "casadi_int *sz_w)",
        f"{{ if (sz_arg) *sz_arg = {len(n_in)}; if (sz_res) *sz_res = {len(n_out)}; "
        "if (sz_iw) *sz_iw = 0; if (sz_w) *sz_w = 0; return 0; }",
        "",
    ])


def compile_lane_map(f: ca.Function, N: int, flags: tuple[str, ...],
                     cache_dir: str | os.PathLike | None = None,
                     compiler: str | None = None, vector_math: bool = False) -> ca.Function:
    """``f.map(N)`` as a compiled external function of :func:`lane_map_source`, built once and
    then loaded from the cache (:func:`crane_pin.symbolic.codegen.compile_source`).

    Parameters
    ----------
    f
        SX function of dense column inputs and outputs.
    N
        Number of columns [-].
    flags
        Compiler flags (a shared library; ``-mavx2`` for the vector registers); ``_LINK``'s
        are added.
    cache_dir, compiler
        As :func:`crane_pin.symbolic.codegen.compile_source`.
    vector_math
        glibc's vector ``sin``, ``cos``, ``tanh``, ... instead of the scalar ones lane by lane
        (needs ``-mavx2``; :func:`vector_math_available` tells whether they link).

    Raises
    ------
    SymbolicError
        As :func:`lane_map_source`, or if no compiler is found or compiling fails.
    """
    if vector_math and "-mavx2" not in flags:
        raise SymbolicError(f"lane map of '{f.name()}': vector_math needs -mavx2 in the flags "
                            f"(libmvec's AVX2 functions take 256-bit registers), got {flags}")
    name = f"lanes{N}_{f.name()}"
    source = lane_map_source(f, N, name, vector_math)
    library = compile_source(name, source, cache_dir, compiler, (*flags, *_LINK),
                             ("mvec",) if vector_math else ())
    return external(name, library)
