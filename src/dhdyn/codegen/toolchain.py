"""The C compiler of the compiled path: which one (:func:`find_compiler`), what identifies it
in the cache keys, and its flags: the optimisation level (:func:`optimisation_level`), the
floating-point flags (:data:`OPT_FLAGS`) and the CPU's instruction set (:func:`target_flags`).
:mod:`dhdyn.codegen.compiled` re-exports these names and puts them together
(``compile_flags``).
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
from functools import cache

from dhdyn.errors import CompilerError


class NoCompilerError(CompilerError):
    """No C compiler was found (the straight-line Python path still works)."""


def find_compiler(compiler: str | None = None) -> str:
    """Path of the C compiler: ``compiler``, else ``$CC``, else ``cc`` or ``gcc`` on the PATH.

    Raises
    ------
    CompilerError
        When none is found.
    """
    names = (
        [compiler] if compiler else [os.environ["CC"]] if os.environ.get("CC") else ["cc", "gcc"]
    )
    for name in names:
        path = shutil.which(name)
        if path:
            return path
    tried = ", ".join(repr(n) for n in names)
    raise NoCompilerError(
        f"no C compiler found (tried {tried}): install gcc or clang, or set CC; "
        "the NumPy methods of the robot (robot.inverse_dynamics, ...) work without one"
    )


@cache
def _compiler_identity(path: str) -> str:
    try:
        run = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=30)
        first = (run.stdout or run.stderr).strip().splitlines()[:1]
    except (OSError, subprocess.SubprocessError):
        first = []
    return f"{path} {first[0] if first else '?'}"


OPT_FLAGS = ("-fno-math-errno", "-ffp-contract=off")
"""Flags of every build besides the optimisation level (:func:`optimisation_level`): no
contraction into FMA keeps the block and the scalar paths bit for bit equal (no -ffast-math:
it changes results). The generated code writes its fused multiply-adds out instead
(``PREFIX_FMA``, :class:`dhdyn.codegen.c.printer.CPrinter`), the same in both. gcc 12's own
contraction (``-ffp-contract=fast``) contracts a block kernel's loop and the scalar function
differently with numeric constants: with ``PREFIX_LIBM_TRIG`` the davinci-xi's batched forward
dynamics differed from its single calls in the last bits in 5 of 13 states, its
forward_dynamics_derivatives in all 12 states of the blocks (not with symbolic constants)."""

OPT_LEVEL = ("-O1", "-ftree-loop-vectorize", "-ftree-slp-vectorize", "-fipa-cp")
"""The optimisation level of a build with gcc: -O1 and three passes of -O2. The loop
vectoriser is for the block kernels of the batch functions (:mod:`dhdyn.codegen.c.block`):
without it their batches are 2 to 3 times slower. The straight-line vectoriser (SLP) packs the
generated fused multiply-adds (``PREFIX_FMA``) of neighbouring statements into vector
instructions, and interprocedural constant propagation specialises a long function's parts
(static in their translation unit, :mod:`dhdyn.codegen.compiled_units`) for their one caller:
with both, ``rnea_derivatives`` per call from Python (``out=``, gcc 12, -march=native, one run
each, load about 1) took 0.90 against 1.17 us for puma560, 1.21 against 1.64 us for the panda,
3.50 against 4.1 to 4.3 us for the random 12-joint chain, 8.3 against 12.8 us for the
24-joint one and 30 against 44 us for the 48-joint one; ``forward_dynamics_derivatives``
1.46 against 1.74, 1.98 against 2.51, 6.3 against 7.3 to 7.9, 22.8 against 27.4 and 113
against 128 us; batches per state within a few per cent either way (the 24- and 48-joint
chains' 10 to 26 % faster). Neither pass alone did it (the 24-joint chain: 12.5 us with SLP
alone, 8.0 with -fipa-cp alone but then 24 % slower batches), nor either without the fused
multiply-adds written out (the panda's in a C loop: 1.45 us with SLP, as without it). The
price is compiler time where parts are long: the build (two cores) of the 12-joint chain
took 12.7 against 12.5 s, of the 24-joint one 38.3 against 27.6 s, of the 48-joint one 74
against 51 s. The rest of -O2 (scheduling, PRE, ...) adds little for more: the whole of -O2
took the panda's rnea_derivatives to 1.03 against 1.15 us in a C loop, at 35 to 40% more
compiler time than -O1 (48 joints: 74 s of CPU against 43 s)."""

OPT_LEVEL_FALLBACK = ("-O2",)
"""The optimisation level with a compiler other than gcc (clang vectorises loops from -O2 and
has no -ftree-loop-vectorize), or one that refuses :data:`OPT_LEVEL`."""


@cache
def optimisation_level(path: str) -> tuple[str, ...]:
    """:data:`OPT_LEVEL` where the compiler at ``path`` is gcc and compiles an empty file
    with it without a warning, else :data:`OPT_LEVEL_FALLBACK`."""
    try:
        macros = subprocess.run(
            [path, "-dM", "-E", "-x", "c", os.devnull], capture_output=True, text=True, timeout=30
        )
        probe = subprocess.run(
            [path, *OPT_LEVEL, "-Werror", "-S", "-x", "c", "-o", os.devnull, os.devnull],
            capture_output=True,
            text=True,
            timeout=30,
        )
    except (OSError, subprocess.SubprocessError):
        return OPT_LEVEL_FALLBACK
    gcc = "__GNUC__" in macros.stdout and "__clang__" not in macros.stdout
    accepted = gcc and macros.returncode == 0 and probe.returncode == 0
    return OPT_LEVEL if accepted else OPT_LEVEL_FALLBACK


@cache
def target_flags(path: str) -> tuple[tuple[str, ...], str]:
    """Flags for this CPU's instruction set and a text identifying it, for the cache keys.

    ``-march=native`` where the compiler takes it (gcc, clang), else nothing. The text holds
    what the compiler makes of the flag (its predefined macros and, with ``-###``, the
    target options it passes on), so a cache shared between machines never loads code built
    for instructions another CPU lacks. ``DHDYN_NATIVE=0`` builds for the compiler's
    default target instead.
    """
    if os.environ.get("DHDYN_NATIVE", "").strip() == "0":
        return (), "generic"
    flags = ("-march=native",)
    try:
        probe = [path, *flags, "-E", "-x", "c", os.devnull]
        macros = subprocess.run([*probe, "-dM"], capture_output=True, text=True, timeout=30)
        driver = subprocess.run([*probe, "-###"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return (), "generic"
    if macros.returncode != 0 or driver.returncode != 0:
        return (), "generic"
    # the driver's commands name the temporary files it would write: keep the options only
    options = re.sub(r"/tmp\S*|\S*\.(?:s|o|i)\b", "", driver.stderr)
    text = "\n".join(sorted(macros.stdout.splitlines())) + "\n" + options
    return flags, "native " + hashlib.sha256(text.encode()).hexdigest()
