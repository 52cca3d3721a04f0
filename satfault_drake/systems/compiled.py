"""The fused controller's loop compiled to machine code (``backend: compiled``).

The same expressions as ``backend: fused`` (:mod:`satfault_drake.systems.fused` composes
the blocks' declarations and plans the shared values), written out as one C function by
:func:`c_source` and compiled by the machine's C compiler when the diagram is built. Drake's
``SymbolicVectorSystem`` walks each expression tree at every evaluation (about 770 nodes, 300
``std::pow`` calls and 350 map lookups for the fig3 loop); the compiled function is the
same arithmetic as straight-line code. pydrake 1.51 binds no ``symbolic::CodeGen`` and its wheel
has no C++ headers, so the generator here is the project's own and the function is called
from one Python ``LeafSystem`` (:class:`CompiledSystem`): one crossing into Python per
evaluation of the loop, where the fused backend has none. The library is also a Python
extension module whose function calls the loop directly (Python's C headers, ``Python.h``, are
needed for it; without them the loop is called through ``ctypes``, whose argument conversion
cost about 3 µs of the 22 µs of an evaluation in the loop). The readouts (the
log's signals, computed after the run from the logged inputs, and J for the run guard) are
compiled the same way, each a ``batch`` function over all samples in one call
(:class:`~satfault_drake.systems.fused.CompiledReadout`).

What changes against the interpreted expressions:

- the operations are the same IEEE operations in the same order except where Drake's
  interpreter groups a product or sum differently (a coefficient times a product), so the
  values agree to rounding (a few units in the last place), not bit for bit;
- Drake's interpreter throws on a division by zero, the square root or logarithm of a
  negative number, and a NaN; the compiled function gives IEEE's inf or NaN there, and the
  run stops with a status all the same (the plant refuses a NaN actuation, the run guard a
  non-finite state);
- it needs a C compiler (``$CC``, else ``cc``, ``gcc`` or ``clang`` on the PATH) when the
  diagram is built; a missing or failing one is a :class:`CompileError`, one line. The source
  and the library are written to a private temporary folder that is removed once the library
  is loaded; the library is kept in memory for the process and in the cache folder of the
  regressors (``$SATFAULT_CACHE_DIR``, else ``~/.cache/satfault_drake``, under ``kernels/``),
  by the hash of its source, the compiler and its flags, with the SHA-256 of its bytes beside
  it. The source is the form of the expressions alone: their numbers (the gains, ū, δ, the
  arm's inertias and lengths) are a parameter array the function reads (``c``,
  :attr:`CSource.constants`), so that the points of a sweep over numbers share one library,
  and compile it once; a power's exponent and the 0, 1 and -1 of the arithmetic's form stay
  in the C (a build where a number is one of them, or two values coincide so that a shared
  value is written once, has C of its own). An entry that does not match (truncated,
  corrupt) is compiled again. The loop is compiled optimized (CFLAGS), the readouts,
  evaluated once per logged sample, unoptimized (READOUT_CFLAGS): the same IEEE operations
  either way.
"""

from __future__ import annotations

import ctypes
import dataclasses as dc
import functools
import hashlib
import importlib.util
import math
import os
import shutil
import subprocess
import sysconfig
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from types import ModuleType

import numpy as np
import pydrake.symbolic as sym
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from satfault_drake.files import BadInput

K = sym.ExpressionKind
F = sym.FormulaKind
COMPILE_TIMEOUT_S = 120.0  # a kernel of the 7-joint arm's loop compiles in a few seconds
CFLAGS = ("-O2", "-fno-math-errno", "-fPIC", "-shared")  # no -ffast-math: IEEE arithmetic
# The readouts' (evaluated once per logged sample, not in the loop): the same IEEE operations,
# unoptimized, since an optimizing compile of the long straight-line code of a 7-joint arm's
# signals takes the most of a build.
READOUT_CFLAGS = ("-O0", "-fno-math-errno", "-fPIC", "-shared")
# Bump when the generated C or its build changes: the libraries cached on disk are then not used.
CACHE_FORMAT = 2

_UNARY = {
    K.Abs: "fabs",
    K.Exp: "exp",
    K.Log: "log",
    K.Sqrt: "sqrt",
    K.Sin: "sin",
    K.Cos: "cos",
    K.Tan: "tan",
    K.Asin: "asin",
    K.Acos: "acos",
    K.Atan: "atan",
    K.Sinh: "sinh",
    K.Cosh: "cosh",
    K.Tanh: "tanh",
    K.Ceil: "ceil",
    K.Floor: "floor",
}
_RELATION = {F.Eq: "==", F.Neq: "!=", F.Gt: ">", F.Geq: ">=", F.Lt: "<", F.Leq: "<="}


@dc.dataclass(frozen=True)
class Library:
    """A compiled library of :func:`c_source` functions."""

    cdll: ctypes.CDLL  # every function, called through ctypes (the readouts' batches)
    # The loop functions as a Python extension module's functions, called with no ctypes
    # conversion (None when Python's C headers are not installed: ctypes then).
    module: ModuleType | None


_LIBRARIES: dict[str, Library] = {}  # source hash -> the loaded library, for this process


# Why backend compiled is refused without a compiler (checks.py refuses the scenario with it).
NO_COMPILER = (
    "compiled needs a C compiler (cc, gcc or clang on the PATH, or $CC) and none was found: "
    "use fused"
)


def unset_function(*args: object) -> None:
    """What a compiled system or readout calls before its library is attached: an error."""
    raise RuntimeError("compiled: the function was not attached (the library not compiled)")


class CompileError(BadInput):
    """The C compiler is missing, failed or timed out: one line (exit status 2 in the CLI)."""


def compiler() -> str | None:
    """The C compiler ``backend: compiled`` uses: ``$CC``, else the first of cc, gcc and clang
    on the PATH; None when there is none."""
    names = [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc", "clang"]
    for name in names:
        found = shutil.which(name)
        if found:
            return found
    return None


class CSource(str):
    """The C of :func:`c_source` functions, with the values one build's function reads from
    its parameter array ``c`` (``constants``, in the order of their slots)."""

    constants: np.ndarray

    def __new__(cls, text: str, constants: Sequence[float] = ()) -> CSource:
        """The C ``text`` and its parameter array's values.

        Args:
            text: the C.
            constants: the values of the slots ``c[0]``, ``c[1]``... the text reads.

        Returns:
            The source.
        """
        source = super().__new__(cls, text)
        source.constants = np.array(constants, dtype=float)
        return source


# The numbers written into the C as they are (every other number is a slot of the parameter
# array): the ones the arithmetic's form gives (a sum's 0, a product's 1, a negation's -1),
# and the non-finite ones.
_LITERAL = (0.0, 1.0, -1.0)


class _Writer:
    """C statements for expressions, one local per shared value (identical subexpressions
    are written once); each number a slot of the parameter array ``c`` (``constants``), but
    the ones of :data:`_LITERAL` and a power's exponent."""

    def __init__(self, names: dict[int, str]) -> None:
        self.names = dict(names)  # variable id -> its C name
        self.lines: list[str] = []
        self._seen: dict[str, str] = {}  # an expression's text -> its local
        self.constants: list[float] = []  # the value of each slot c[k]

    def number(self, x: float) -> str:
        """The number ``x`` as C: a new slot of ``c`` holding it, or (:data:`_LITERAL`) the
        literal."""
        if x in _LITERAL or not math.isfinite(x):
            return _number(x)
        self.constants.append(float(x))
        return f"c[{len(self.constants) - 1}]"

    def local(self, e: sym.Expression) -> str:
        """``e`` as a C local (written once for identical expressions); its name."""
        key = e.to_string()  # (pydrake's Expression is not hashable)
        if key not in self._seen:
            value = self.expr(e)
            self._seen[key] = name = f"s{len(self.lines)}"
            self.lines.append(f"  const double {name} = {value};")
        return self._seen[key]

    def expr(self, e: sym.Expression) -> str:
        kind = e.get_kind()
        if kind == K.Constant:
            return self.number(e.Evaluate())
        if kind == K.Var:
            return self.names[next(iter(e.GetVariables())).get_id()]
        _, args = e.Unapply()
        if kind in (K.Add, K.Mul):  # args: the constant, then the terms (factors)
            op = " + " if kind == K.Add else " * "
            return "(" + op.join([self.arg(a) for a in args]) + ")"
        if kind == K.Div:
            return f"({self.arg(args[0])} / {self.arg(args[1])})"
        if kind == K.Pow:  # (an exponent that is a number stays one: pow(x, 2.0) is x * x)
            exponent = args[1]
            if exponent.get_kind() == K.Constant:
                return f"pow({self.arg(args[0])}, {_number(exponent.Evaluate())})"
            return f"pow({self.arg(args[0])}, {self.arg(exponent)})"
        if kind == K.Atan2:
            return f"atan2({self.arg(args[0])}, {self.arg(args[1])})"
        if kind in _UNARY:
            return f"{_UNARY[kind]}({self.arg(args[0])})"
        if kind == K.Max:  # std::max(a, b): (a < b) ? b : a
            a, b = self.arg(args[0]), self.arg(args[1])
            return f"({a} < {b} ? {b} : {a})"
        if kind == K.Min:  # std::min(a, b): (b < a) ? b : a
            a, b = self.arg(args[0]), self.arg(args[1])
            return f"({b} < {a} ? {b} : {a})"
        if kind == K.IfThenElse:
            cond = self.formula(args[0])
            return f"({cond} ? {self.arg(args[1])} : {self.arg(args[2])})"
        if kind == K.NaN:
            return "NAN"
        raise ValueError(f"compiled: an expression of kind {kind} cannot be compiled: {e}")

    def arg(self, a: object) -> str:
        if isinstance(a, sym.Expression):
            # a subexpression other than a leaf gets its own local, so that a value the
            # expressions share is computed once (a leaf as expr writes it)
            kind = a.get_kind()
            if kind == K.Constant:
                return self.number(a.Evaluate())
            if kind == K.Var:
                return self.names[next(iter(a.GetVariables())).get_id()]
            return self.local(a)
        return self.number(float(a))  # type: ignore[arg-type]

    def formula(self, f: sym.Formula) -> str:
        kind = f.get_kind()
        if kind == F.True_:
            return "1"
        if kind == F.False_:
            return "0"
        _, args = f.Unapply()
        if kind in _RELATION:
            return f"({self.arg(args[0])} {_RELATION[kind]} {self.arg(args[1])})"
        if kind in (F.And, F.Or):
            op = " && " if kind == F.And else " || "
            return "(" + op.join(self.formula(a) for a in args) + ")"
        if kind == F.Not:
            return f"(!{self.formula(args[0])})"
        raise ValueError(f"compiled: a formula of kind {kind} cannot be compiled: {f}")


def _number(x: float) -> str:
    x = float(x)
    if math.isnan(x):
        return "NAN"
    if math.isinf(x):
        return "INFINITY" if x > 0 else "(-INFINITY)"
    return repr(x)


def c_source(
    inputs: Sequence[sym.Variable],
    time: sym.Variable,
    levels: Sequence[Sequence[tuple[sym.Variable, sym.Expression]]],
    outputs: Sequence[sym.Expression],
    name: str = "loop",
) -> CSource:
    """The C function ``void NAME(const double *u, double t, double *y, const double *c)``
    (``name``, default ``loop``): ``y`` the ``outputs`` from the ``inputs`` ``u`` and the time
    ``t``, the shared values of ``levels`` (each level reads only the levels before it)
    computed first, each once; and ``NAME_batch``, it at each of ``k`` samples (rows of ``m``
    inputs, of ``p`` outputs). The numbers of the expressions (gains, bounds, the arm's
    inertias...) are read from the parameter array ``c``, the source's ``constants``: the C
    is that of the expressions' form, so a build whose numbers alone differ has the same C,
    and the same compiled library (:func:`compile_library`). Sources of different names
    compile into one library.

    Args:
        inputs: the variables of ``u``, in order.
        time: the time's variable.
        levels: the shared values, (variable, expression), level by level.
        outputs: the expressions of ``y``.
        name: the function's name.

    Returns:
        The C, with the values of ``c``.
    """
    names = {v.get_id(): f"u[{k}]" for k, v in enumerate(inputs)}
    names[time.get_id()] = "t"
    writer = _Writer(names)
    for level in levels:
        for v, e in level:
            writer.names[v.get_id()] = writer.local(e) if _compound(e) else writer.expr(e)
    results = [writer.expr(e) if not _compound(e) else writer.local(e) for e in outputs]
    body = writer.lines + [f"  y[{k}] = {r};" for k, r in enumerate(results)]
    text = "\n".join(
        [
            f"/* generated by satfault_drake.systems.compiled: {name} */",
            "#include <math.h>",
            f"const int {name}_constants_count = {len(writer.constants)};",
            f"void {name}(const double *u, double t, double *y, const double *restrict c) {{",
            "  (void)t;",
            "  (void)c;",
            *body,
            "}",
            f"void {name}_batch(const double *c, const double *u, const double *t, long k,",
            "    long m, long p, double *y) {",
            f"  for (long i = 0; i < k; ++i) {name}(u + i * m, t[i], y + i * p, c);",
            "}",
            "",
        ]
    )
    return CSource(text, writer.constants)


def _compound(e: sym.Expression) -> bool:
    return e.get_kind() not in (K.Var, K.Constant)


def compile_kernel(source: str, name: str, inputs: int, outputs: int) -> Callable:
    """The function ``name`` of the C ``source`` (:func:`c_source`), of ``inputs`` inputs
    and ``outputs`` outputs, compiled and loaded (:func:`kernel`), reading the source's
    constants."""
    library = compile_library(source, [(name, inputs, outputs)])
    return kernel(library, name, inputs, outputs, getattr(source, "constants", None))


def kernel(
    library: Library,
    name: str,
    inputs: int,
    outputs: int,
    constants: Sequence[float] | np.ndarray | None = None,
) -> Callable:
    """The function ``name`` of a library of :func:`c_source` functions, called as
    ``f(u, t, y)`` with ``u`` and ``y`` float64 arrays of ``inputs`` and ``outputs`` values
    (``y`` written), reading ``constants`` (its source's, :attr:`CSource.constants`) as its
    parameter array: the extension module's entry point when the library has one, else the
    ctypes function behind a check of the arrays. Either refuses ``constants`` of another
    length than the function reads (ValueError)."""
    c = np.array(() if constants is None else constants, dtype=float)  # (a copy of its own)
    if library.module is not None and hasattr(library.module, name):
        return functools.partial(getattr(library.module, name), c)
    expected = constants_count(library, name)
    if c.size != expected:
        raise ValueError(
            f"{name}: c must be the constants of its source, float64 ({expected}, not {c.size})"
        )
    function = getattr(library.cdll, name)
    function.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_void_p, ctypes.c_void_p]
    function.restype = None
    # Buffers of its own, their addresses taken once (an array's .ctypes.data costs more than
    # the call); u is copied in, y out.
    u_buffer, y_buffer = np.zeros(inputs), np.zeros(outputs)
    u_address, y_address, c_address = u_buffer.ctypes.data, y_buffer.ctypes.data, c.ctypes.data

    def call(u: np.ndarray, t: float, y: np.ndarray) -> None:
        if u.shape != (inputs,) or y.shape != (outputs,) or y.dtype != np.float64:
            raise ValueError(
                f"{name}: u must be {inputs} and y {outputs} float64 values, contiguous"
            )
        u_buffer[:] = u
        function(u_address, t, y_address, c_address)
        y[:] = y_buffer

    call.constants = c  # type: ignore[attr-defined]  # (kept alive with the function)
    return call


def batch(library: Library, name: str) -> Callable:
    """The function ``name``_batch of a library of :func:`c_source` functions, typed: called
    with the addresses of the parameter array, the inputs (k, m) and the times (k), then k,
    m, p and the address of the outputs (k, p)."""
    function = getattr(library.cdll, f"{name}_batch")
    function.argtypes = [
        ctypes.c_void_p,
        ctypes.c_void_p,
        ctypes.c_void_p,
        *[ctypes.c_long] * 3,
        ctypes.c_void_p,
    ]
    function.restype = None
    return function


def constants_count(library: Library, name: str) -> int:
    """How many values the function ``name`` of the library reads from its parameter array."""
    return ctypes.c_int.in_dll(library.cdll, f"{name}_constants_count").value


def python_include() -> str | None:
    """The folder of Python's C headers (Python.h), None when they are not installed."""
    folder = sysconfig.get_paths().get("include")
    return folder if folder and os.path.isfile(os.path.join(folder, "Python.h")) else None


def _module_source(module: str, names: Sequence[tuple[str, int, int]]) -> str:
    """The C of an extension module ``module`` whose functions ``name(c, u, t, y)`` call the
    :func:`c_source` functions of those names, for each (name, inputs, outputs) of ``names``:
    ``c``, ``u`` and ``y`` contiguous float64 buffers (numpy arrays, checked: ``c`` the
    function's parameter array, ``u`` and ``y`` of those sizes), ``t`` the time. A call
    through ctypes converts its arguments through libffi: about 3.5 µs in a simulation's
    loop; this call, the C included, about 0.5 µs (README, Performance)."""
    lines = ["#define PY_SSIZE_T_CLEAN", "#include <Python.h>"]
    for name, m, p in names:
        lines += [
            f"static PyObject *{name}_py(PyObject *self, PyObject *const *a, Py_ssize_t n) {{",
            "  (void)self;",
            "  Py_buffer c, u, y;",
            "  if (n != 4) {",
            f'    PyErr_SetString(PyExc_TypeError, "{name}(c, u, t, y): 4 arguments");',
            "    return NULL;",
            "  }",
            "  double t = PyFloat_AsDouble(a[2]);",
            "  if (t == -1.0 && PyErr_Occurred()) return NULL;",
            "  const int in = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT;",
            "  if (PyObject_GetBuffer(a[0], &c, in) < 0) return NULL;",
            "  if (PyObject_GetBuffer(a[1], &u, in) < 0) {",
            "    PyBuffer_Release(&c);",
            "    return NULL;",
            "  }",
            "  if (PyObject_GetBuffer(a[3], &y, in | PyBUF_WRITABLE) < 0) {",
            "    PyBuffer_Release(&c);",
            "    PyBuffer_Release(&u);",
            "    return NULL;",
            "  }",
            f"  const char *bad = (c.len != 8 * (Py_ssize_t){name}_constants_count",
            "      || c.itemsize != 8 || !c.format || c.format[0] != 'd')",
            f'    ? "{name}: c must be the constants of its source, float64" : NULL;',
            f"  if (u.len != {8 * m} || y.len != {8 * p} || u.itemsize != 8 || y.itemsize != 8",
            "      || !u.format || !y.format || u.format[0] != 'd' || y.format[0] != 'd')",
            f'    bad = "{name}: u must be {m} and y {p} float64 values, contiguous";',
            "  if (!bad)",
            f"    {name}((const double *)u.buf, t, (double *)y.buf, (const double *)c.buf);",
            "  PyBuffer_Release(&c);",
            "  PyBuffer_Release(&u);",
            "  PyBuffer_Release(&y);",
            "  if (bad) {",
            "    PyErr_SetString(PyExc_ValueError, bad);",
            "    return NULL;",
            "  }",
            "  Py_RETURN_NONE;",
            "}",
        ]
    lines.append("static PyMethodDef methods[] = {")
    lines += [
        f'  {{"{name}", (PyCFunction)(void (*)(void)){name}_py, METH_FASTCALL, NULL}},'
        for name, _, _ in names
    ]
    lines += [
        "  {NULL, NULL, 0, NULL}",
        "};",
        f'static struct PyModuleDef module = {{PyModuleDef_HEAD_INIT, "{module}", NULL, -1,',
        "  methods};",
        f"PyMODINIT_FUNC PyInit_{module}(void) {{ return PyModule_Create(&module); }}",
        "",
    ]
    return "\n".join(lines)


def compile_library(
    source: str,
    entry_points: Sequence[tuple[str, int, int]] = (),
    flags: Sequence[str] = CFLAGS,
) -> Library:
    """The C ``source`` (one or more :func:`c_source` functions) compiled with ``flags`` and
    loaded, kept for the process by the source's hash and on disk (:func:`cached_library`);
    the functions of ``entry_points`` (name, inputs, outputs) also as a Python extension
    module's (:func:`kernel`) when Python's headers are installed and compile (else the
    library alone, called through ctypes). Raises CompileError when there is no C compiler,
    or with the compiler's first error line when it fails or takes over COMPILE_TIMEOUT_S."""
    include = python_include() if entry_points else None
    cc = compiler()
    meta = f"{CACHE_FORMAT}\n{list(entry_points)}\n{include}\n{cc}\n{list(flags)}"
    key = hashlib.sha256(f"{source}\n{meta}".encode()).hexdigest()
    if key in _LIBRARIES:
        return _LIBRARIES[key]
    module_name = f"_satfault_kernel_{key[:16]}"
    loaded = cached_library(key, module_name, include is not None)
    if loaded is not None:
        _LIBRARIES[key] = loaded
        return loaded
    if cc is None:
        raise CompileError(f"backend {NO_COMPILER}")
    with tempfile.TemporaryDirectory(prefix="satfault-kernel-") as folder:
        library, module = os.path.join(folder, "loop.so"), None
        if include is not None:  # the loop's entry points too; if the headers fail, ctypes
            with_module = f"{source}\n{_module_source(module_name, entry_points)}"
            if _build(cc, with_module, [*flags, "-I", include], library) is None:
                module = _load_module(module_name, library)
        if module is None:  # (a file of its own: the first may be loaded)
            library = os.path.join(folder, "plain.so")
            error = _build(cc, source, list(flags), library)
            if error is not None:
                raise CompileError(error)
        _store(key, library, module is not None)
        loaded = Library(ctypes.CDLL(library), module)  # loaded: the files may go
    _LIBRARIES[key] = loaded
    return loaded


def kernel_cache_dir() -> Path:
    """The folder of the compiled libraries: ``kernels/`` in the regressors' cache folder
    (:func:`satfault_drake.urdf_regressor.cache_dir`)."""
    from satfault_drake.urdf_regressor import cache_dir

    return cache_dir() / "kernels"


def _cache_paths(key: str) -> tuple[Path, Path]:
    """(the library, its SHA-256) of a cache entry."""
    folder = kernel_cache_dir()
    return folder / f"kernel-{key[:40]}.so", folder / f"kernel-{key[:40]}.sha256"


def cached_library(key: str, module_name: str, with_module: bool) -> Library | None:
    """The compiled library of ``key`` from the disk cache (next to the regressors',
    ``satfault_drake.urdf_regressor.cache_dir``), or None: none there, or one whose bytes do
    not match the SHA-256 stored beside it (truncated or corrupt: it is built again)."""
    library, digest = _cache_paths(key)
    try:
        data, expected = library.read_bytes(), digest.read_text().split()
    except OSError:
        return None
    if len(expected) != 2 or expected[0] != hashlib.sha256(data).hexdigest():
        return None
    module = None
    if with_module and expected[1] == "module":
        module = _load_module(module_name, str(library))
        if module is None:
            return None
    try:
        return Library(ctypes.CDLL(str(library)), module)
    except OSError:
        return None


def _store(key: str, built: str, with_module: bool) -> None:
    """Copies a built library into the disk cache, atomically (the library, then its hash);
    a cache that cannot be written is a warning, the run goes on."""
    library, digest = _cache_paths(key)
    try:
        library.parent.mkdir(parents=True, exist_ok=True)
        data = Path(built).read_bytes()
        kind = "module" if with_module else "plain"
        stamp = f"{hashlib.sha256(data).hexdigest()} {kind}\n".encode()
        for path, content in ((library, data), (digest, stamp)):
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            try:
                with os.fdopen(fd, "wb") as f:
                    f.write(content)
                os.replace(tmp, path)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
    except OSError as e:
        warnings.warn(f"compiled library not cached ({library.parent}: {e})", stacklevel=3)


def _build(cc: str, source: str, flags: list[str], library: str) -> str | None:
    """Compiles ``source`` into the shared library ``library`` (its C file beside it);
    returns None, or the one-line reason it failed. Raises CompileError when it takes over
    COMPILE_TIMEOUT_S."""
    c_file = f"{os.path.splitext(library)[0]}.c"
    with open(c_file, "w") as f:
        f.write(source)
    try:
        done = subprocess.run(
            [cc, *flags, "-o", library, c_file, "-lm"],
            capture_output=True,
            text=True,
            timeout=COMPILE_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        raise CompileError(
            f"backend compiled: {os.path.basename(cc)} took over {COMPILE_TIMEOUT_S:g} s"
        ) from None
    if done.returncode == 0:
        return None
    first = (done.stderr.strip().splitlines() or ["(no message)"])[0]
    return f"backend compiled: {os.path.basename(cc)} failed: {first}"


def _load_module(name: str, library: str) -> ModuleType | None:
    """The extension module ``name`` of ``library``, not entered in sys.modules; None when
    it does not load."""
    try:
        spec = importlib.util.spec_from_file_location(name, library)
        if spec is None or spec.loader is None:
            return None
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except ImportError:
        return None
    return module


class CompiledSystem(LeafSystem):
    """A stateless system whose one output is a compiled function of its one input and the
    time (:func:`c_source`)."""

    def __init__(
        self, name: str, kernel: Callable | None, inputs: int, outputs: int, time: bool
    ) -> None:
        super().__init__()
        self.set_name(name)
        # (set_kernel gives it when the library, the loop's and the readouts', is compiled)
        self._kernel: Callable = kernel or unset_function
        self._u_port = self.DeclareVectorInputPort("u0", inputs)
        self._y = np.zeros(outputs)  # the kernel writes y here
        tickets = {self.input_port_ticket(self._u_port.get_index())}
        if time:
            tickets.add(self.time_ticket())
        self._y_port = self.DeclareVectorOutputPort(
            "y0", outputs, self._calc, prerequisites_of_calc=tickets
        )

        self.set_tick(None)

    def set_kernel(self, kernel: Callable) -> None:
        self._kernel = kernel

    def set_tick(self, tick: Callable[[], None] | None, every: int = 1) -> None:
        """Calls ``tick`` after every ``every`` evaluations of the output (None: never). The
        run guard's clock where this system is evaluated at every derivative evaluation: a
        count here costs less than a monitor after every step (simulate.py)."""
        self._tick = tick or _no_tick
        self._every = every if tick else 1 << 62
        self._countdown = self._every

    def _calc(self, context: Context, output: BasicVector) -> None:
        self._kernel(self._u_port.Eval(context), context.get_time(), self._y)
        output.SetFromVector(self._y)
        self._countdown -= 1
        if not self._countdown:
            self._countdown = self._every
            self._tick()


def _no_tick() -> None:
    pass
