"""numba's first-use set-up, done once per process before the first kernel runs.

Before every compile and every load from its cache numba refreshes its CPU target: imports
and registers all of numba's typing and lowering and starts its runtime (0.15-0.25 s in a
warm render). The kernels load from the cache without it (:func:`lean_cache_loads`),
without parsing the bitcode numba keeps for linking them (:func:`lazy_linking_modules`) and
without importing the numba modules whose functions are compiled into them
(:func:`lean_environments`); numba itself is imported without scipy and yaml
(:func:`import_numba`). The first refresh of a process, when something compiles
(:func:`at_first_refresh`), is made without two costs that come with it:

* numba checks for a BLAS by importing ``scipy.linalg.cython_blas``, which runs all of
  scipy.linalg's ``__init__`` first (0.1 s of CPU with the numpy submodules it imports, and
  a second OpenBLAS whose worker thread spins). No kernel calls BLAS. The extension module is
  loaded on its own for numba's check and taken out of ``sys.modules`` after it, so that a
  later ``import scipy.linalg`` (or numba's own, should a kernel ever call BLAS) runs as
  usual and finds the same module.
* numba copies an inlined function's IR a block at a time, each copy copying the function's
  whole scope (:func:`faster_inlining`, installed then): the demo's cold first run took
  36–40 s against 20–24 s with one copy.

And :func:`set_up_numba` sets ``OMP_WAIT_POLICY`` to ``PASSIVE`` unless it is set already,
before numba loads its OpenMP threading layer: a frame runs a few parallel loops, and
between them libgomp's default policy keeps the idle threads spinning, taking the cores
from the main thread and from other processes (0.1 s of CPU in a warm demo render); a
sleeping thread wakes in microseconds. It also makes numba compare compile flags faster
(:func:`faster_flag_comparison`): they were 13 % of the CPU of compiling the demo's kernels
on an empty cache; and while numba compiles, the cyclic garbage collector runs less often
(:func:`collect_less_while_compiling`): its collections were 6-8 % of that CPU.

The kernels are compiled at LLVM's ``-O1`` instead of numba's default ``-O3`` unless
``NUMBA_OPT`` is set (:func:`use_default_opt_level`), and processes that compile into one
cache folder at the same time cannot leave a specialisation's index entry pointing at
another's machine code (:func:`safe_cache_writes`).

This module is outside ``engine/kernels/`` on purpose: every edit there drops the kernels'
cache (:func:`engine.kernels.drop_stale_cache`).
"""

from __future__ import annotations

import contextlib
import gc
import importlib.machinery
import importlib.util
import itertools
import os
import sys
import types

_done = False

OPT_LEVEL = "1"
"""The LLVM optimisation level (``NUMBA_OPT``) the kernels are compiled at unless the
environment sets one (:func:`use_default_opt_level`)."""


def use_default_opt_level() -> None:
    """Set ``NUMBA_OPT`` to :data:`OPT_LEVEL` in this process's environment unless it is set,
    before numba compiles anything; the compile-ahead worker and local Dask workers inherit it.

    Why: at ``-O1`` the kernels compile in less time and run faster than at numba's default
    ``-O3``, with the same bits (no kernel uses ``fastmath``, so LLVM keeps IEEE semantics at
    every level). On the project's 2-core AMD EPYC VM (Zen 3, AVX2), each measured back to
    back with its own fresh cache: the demo's cold first run 26.6 s and 45.7 s of CPU against
    30.1 s and 54.8 s; 1080p frames (median of 7) on the benchmark scene 57–66 against 70 ms
    (RGB) and 57–58 against 69–71 ms (N = 31), on the high-coverage scene 64–75 against
    86–94 ms, the demo scene with its shadows 68–102 against 99–106 ms; the 64 images of
    the check set (every scene of data/scenes, shadows, textures, transmission) bit for bit
    the same (docs/benchmarks.md, "Optimisation level"). Why ``-O3`` runs slower here is not
    known: its machine code is barely larger (the cached kernels 0–6 % larger, but
    ``view_vectors``, 40 %).

    numba reads its ``NUMBA_`` environment again before every compile
    (``numba.core.config.reload_config``), so this holds even when numba was imported first;
    a ``NUMBA_OPT`` set by the user is left as it is. Other numba code in the process is
    compiled at the same level. The kernels' cache does not record the level: kernels
    cached at another level are loaded as they are (the same bits)."""
    os.environ.setdefault("NUMBA_OPT", OPT_LEVEL)


def passive_omp_threads() -> None:
    """Set ``OMP_WAIT_POLICY`` to ``PASSIVE`` in this process's environment unless it is set
    (the module docstring says why). libgomp reads it once, when numba first loads it: at a
    kernel's first ``prange``, or at a caller's ``numba.set_num_threads``, which may come
    before any render. So this runs when the kernels are imported, not only in
    :func:`set_up_numba`: a script that set numba's threads before its first render had
    libgomp's threads spinning against the rasterizer's (its parts 14–20 ms instead of
    11–12; docs/benchmarks.md, "Tiles in rows")."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


_SCIPY_PROBE = "    try:\n        import scipy\n    except ImportError:\n        pass\n"
_YAML_PROBE = "try:\n    import yaml\n    _HAVE_YAML = True\nexcept ImportError:\n    _HAVE_YAML = False\n"
_YAML_USE = "yaml.safe_load(f)"


def import_numba() -> None:
    """Import numba without the two imports of other packages its import makes for things a
    render does not use; does nothing when numba is imported already or its files do not
    hold the expected text (then ``import numba`` is numba's own).

    * numba imports scipy (24 ms here, with the scipy modules its ``__init__`` imports) only
      to refuse a scipy older than 1.0; the import of ``numba/__init__.py`` runs with
      ``sys.modules["scipy"] = None``, so its ``import scipy`` fails as it does where scipy
      is not installed, and numba goes on. The entry is taken out afterwards: the first
      compile's BLAS check and colour-science import scipy as usual.
    * numba's configuration imports yaml (24 ms) to read a ``.numba_config.yaml`` in the
      current folder, if there is one. It gets a stand-in module whose first attribute
      access imports yaml, so that such a file is still read (when numba reloads its
      configuration, as every compile does) and yaml is imported only then.
    """
    if "numba" in sys.modules:
        return
    spec = importlib.util.find_spec("numba")
    folder = os.path.dirname(spec.origin) if spec is not None and spec.origin else None
    if folder is None:
        return
    try:
        with open(os.path.join(folder, "__init__.py"), encoding="utf-8") as f:
            init = f.read()
        with open(os.path.join(folder, "core", "config.py"), encoding="utf-8") as f:
            config = f.read()
    except OSError:
        return
    stand_ins = {}
    if "scipy" not in sys.modules and _SCIPY_PROBE in init:
        stand_ins["scipy"] = None
    if "yaml" not in sys.modules and _YAML_PROBE in config and config.count("yaml.") == 1 \
            and _YAML_USE in config and importlib.util.find_spec("yaml") is not None:
        stand_ins["yaml"] = _LazyModule("yaml")  # (without yaml, numba's probe says so itself)
    sys.modules.update(stand_ins)
    try:
        import numba  # noqa: F401
    finally:
        for name, stand_in in stand_ins.items():
            if sys.modules.get(name, 0) is stand_in:
                del sys.modules[name]


class _LazyModule(types.ModuleType):
    """A module whose first attribute access imports the real one of its name and forwards
    to it (:func:`import_numba`'s yaml)."""

    def __getattr__(self, attribute: str):
        if attribute.startswith("__"):
            raise AttributeError(attribute)
        return getattr(importlib.import_module(self.__name__), attribute)


def set_up_numba() -> None:
    """numba's set-up, once per process, as the module docstring says. Silent when numba's
    internals differ or the JIT is disabled: the first kernel call then refreshes numba's
    CPU target as numba does."""
    global _done
    if _done:
        return
    _done = True
    passive_omp_threads()
    use_default_opt_level()  # before the CPU target's code generator is made
    try:
        from numba.core import config
        from numba.core.registry import cpu_target
    except ImportError:
        return
    if config.DISABLE_JIT:
        return
    # numba read NUMBA_OPT when it was imported; if that was before use_default_opt_level, the
    # code generator made with the CPU target context would take the old level (each compile
    # reloads the configuration, the code generator is made once)
    config.reload_config()
    faster_flag_comparison()
    collect_less_while_compiling()
    at_first_refresh()
    if not lean_cache_loads():  # numba refreshes before its first cached load: now, then
        cpu_target.target_context.refresh()


COMPILE_GC_THRESHOLDS = (50_000, 20, 100)
"""The garbage collector's thresholds (``gc.set_threshold``) while numba compiles."""

_compile_collection = None
"""The listener :func:`collect_less_while_compiling` registered, once per process."""


def collect_less_while_compiling() -> bool:
    """Register a numba compile-event listener (``numba:compile``, which numba signals only
    when it compiles, not when it loads a cached function): from the start of the outermost
    compile to its end (numba compiles a callee inside its caller's compile; an error ends it
    too) the garbage collector's thresholds are :data:`COMPILE_GC_THRESHOLDS` instead of the
    process's (Python's default: 700, 10, 10), which are set again after it. True if
    registered (now or before), False where numba has no event API.

    Why: a compile makes millions of short-lived objects (IR nodes, types, LLVM IR text), and
    at the default thresholds the collector ran 1,841 times in the render's process of a cold
    demo render and 1,184 times in its compile-ahead worker, 1.2-1.5 and 1.0 s of their
    16-20 s of CPU, each full collection scanning every object the compiles keep. With this
    listener it runs 92 and 161 times (most of them outside the compiles), 0.5-0.7 and
    0.4-0.5 s; the processes' peak memory grew from 255 to 276 MB and from 260 to 277 MB
    (docs/benchmarks.md, "Start-up and compile time").
    The collector is not turned off: garbage cycles are still collected during a compile.
    numba signals the event under its global compiler lock, so compiles in several threads
    take turns and one depth count serves them; the thresholds are the process's, so other
    threads collect less during a compile too."""
    global _compile_collection
    if _compile_collection is not None:
        return True
    try:
        from numba.core import event
    except ImportError:
        return False

    class CompileCollection(event.Listener):
        def __init__(self) -> None:
            self.depth = 0
            self.saved: tuple[int, ...] | None = None

        def on_start(self, ev) -> None:
            if self.depth == 0:
                self.saved = gc.get_threshold()
                gc.set_threshold(*COMPILE_GC_THRESHOLDS)
            self.depth += 1

        def on_end(self, ev) -> None:
            self.depth -= 1
            if self.depth == 0 and self.saved is not None:
                gc.set_threshold(*self.saved)
                self.saved = None

    _compile_collection = CompileCollection()
    event.register("numba:compile", _compile_collection)
    return True


def at_first_refresh() -> bool:
    """Make numba's first CPU-target refresh in the process (``CPUContext.
    load_additional_registries``: the first compile, or a cached load of a function outside
    the kernels, :func:`lean_cache_loads`) find scipy's BLAS with ``scipy.linalg.cython_blas``
    loaded on its own (:func:`load_alone`), not with all of scipy.linalg, as the module
    docstring says, and install :func:`faster_inlining` first; True if done (numba
    0.60–0.69), False otherwise (:func:`faster_inlining` is then installed now).

    Why at the first refresh: a render whose kernels are all cached never refreshes
    (:func:`lean_cache_loads`), and importing numba's inlining module for the patch took
    0.06–0.1 s of its start-up; a compile refreshes before it types or inlines anything."""
    CPUContext = _numba_class("numba.core.cpu", "CPUContext", ("load_additional_registries",))
    if CPUContext is None:
        faster_inlining()
        return False
    numba_load = CPUContext.load_additional_registries
    if getattr(numba_load, "_spectrashade", False):
        return True
    first = [True]

    def load_additional_registries(self):
        if not first[0]:
            return numba_load(self)
        first[0] = False
        faster_inlining()
        blas = load_alone("scipy.linalg.cython_blas")
        try:
            return numba_load(self)
        finally:
            if blas is not None:
                sys.modules.pop("scipy.linalg.cython_blas", None)

    load_additional_registries._spectrashade = True
    load_additional_registries._numba_original = numba_load
    CPUContext.load_additional_registries = load_additional_registries
    return True


_KERNEL_MODULES = "engine.kernels."
_LOAD_REFRESH = "target_context.refresh()"


def lean_cache_loads() -> bool:
    """Let the engine's kernels load from numba's cache without the CPU-target refresh numba
    does before every load (``numba.core.caching.Cache.load_overload``), starting only
    numba's runtime; True if done (numba 0.60–0.69 whose method has the expected text),
    False otherwise.

    Why: the refresh imports and registers numba's typing and lowering of every builtin,
    numpy function and extension, which a *compile* needs and does itself
    (``CompilerBase.__init__`` refreshes both contexts), while a cached function's machine
    code needs only the symbols it links to: numba's runtime (NRT, registered by
    ``rtsys.initialize``, done here), its C helpers and the C maths library (registered when
    the CPU target context is made) and the threading layer (started by the cached
    function's own ``reload_init``), and the hash secret ``numba.cpython.hashing``
    registers when it is imported (imported here). Those are all the symbols numba registers
    (its ``llvmlite.binding.add_symbol`` calls); a symbol missing when machine code is
    loaded ends the process (LLVM's MCJIT), so functions of other modules, which a
    third-party numba extension might serve, load as numba loads them. In a warm render of
    the demo the refresh took 0.15–0.25 s of about 1.1 s; a compile later in the process
    refreshes as usual."""
    cls = _numba_class("numba.core.caching", "Cache", (
        "load_overload", "_load_overload", "_guard_against_spurious_io_errors"))
    if cls is None:
        return False
    from numba.core.runtime import rtsys

    numba_load = cls.load_overload
    if getattr(numba_load, "_spectrashade", False):
        return True
    if _LOAD_REFRESH not in _function_source(numba_load):
        return False

    def load_overload(self, sig, target_context):
        module = getattr(getattr(self, "_py_func", None), "__module__", None) or ""
        if not module.startswith(_KERNEL_MODULES):
            return numba_load(self, sig, target_context)
        rtsys.initialize(target_context)
        import numba.cpython.hashing  # noqa: F401  (its symbols, registered on import)
        _lean_load[0] = True  # numba loads under its compiler lock: one load at a time
        try:
            with self._guard_against_spurious_io_errors():
                return self._load_overload(sig, target_context)
        finally:
            _lean_load[0] = False

    load_overload._spectrashade = True
    load_overload._numba_original = numba_load
    cls.load_overload = load_overload
    lazy_linking_modules()
    lean_environments()
    cached_runtime()
    return True


_lean_load = [False]
_PARSE_SHARED = "self._shared_module = ll.parse_bitcode(shared_bitcode)"
_LOAD_SYMBOLS = "self._codegen._engine._load_defined_symbols(self._shared_module)"


def lazy_linking_modules() -> bool:
    """Let a kernel loaded by :func:`lean_cache_loads` parse the LLVM bitcode numba caches
    with its machine code (the module another function's compile links in) only when a
    compile links it; True if done (numba 0.60–0.69 whose ``CPUCodeLibrary._unserialize``
    has the expected text), False otherwise.

    Why: numba parses that bitcode on every load, to link it later and to list the symbols
    the library defines (which its JIT engine checks before it looks a symbol up); a render
    links none, and the eleven kernels of the demo hold 0.95 MB of it: 90 ms of a warm
    render's 0.17 s of loading. The symbols are read instead from the machine code's ELF
    symbol table (:func:`elf_defined_symbols`), which lists the same names (every kernel's
    were compared, tests/test_startup.py); machine code that is not 64-bit little-endian
    ELF is loaded as numba loads it."""
    cls = _numba_class("numba.core.codegen", "CPUCodeLibrary", (
        "_unserialize", "_get_module_for_linking", "_set_compiled_object",
        "_finalize_final_module"))
    if cls is None:
        return False
    numba_unserialize = cls.__dict__["_unserialize"].__func__
    if getattr(numba_unserialize, "_spectrashade", False):
        return True
    source = _function_source(numba_unserialize)
    if _PARSE_SHARED not in source or _LOAD_SYMBOLS not in source:
        return False
    numba_linking = cls._get_module_for_linking
    import llvmlite.binding as ll

    def _unserialize(cls_, codegen_, state):
        name, kind, data = state
        symbols = elf_defined_symbols(data[0]) if _lean_load[0] and kind == "object" else None
        if symbols is None:
            return numba_unserialize(cls_, codegen_, state)
        object_code, shared_bitcode = data
        self = codegen_.create_library(name)
        assert isinstance(self, cls_)
        self.enable_object_caching()
        self._set_compiled_object(object_code)
        self._spectrashade_bitcode = shared_bitcode
        self._finalize_final_module()
        self._codegen._engine._defined_symbols |= symbols
        return self

    def _get_module_for_linking(self):
        bitcode = self.__dict__.pop("_spectrashade_bitcode", None)
        if bitcode is not None and self._shared_module is None:
            self._shared_module = ll.parse_bitcode(bitcode)
        return numba_linking(self)

    _unserialize._spectrashade = True
    _unserialize._numba_original = numba_unserialize
    _get_module_for_linking._numba_original = numba_linking
    cls._unserialize = classmethod(_unserialize)
    cls._get_module_for_linking = _get_module_for_linking
    return True


_IMPORT_FOR_GLOBALS = "mod = importlib.import_module(modname)\n    env = Environment(mod.__dict__)"


def lean_environments() -> bool:
    """Let a kernel loaded by :func:`lean_cache_loads` rebuild the environments of numba's
    own functions compiled into it without importing their modules; True if done (numba
    0.60–0.69 whose ``numba.core.environment._rebuild_env`` has the expected text).

    Why: numba pickles a compiled function's environment (``Environment``: the constants it
    raises exceptions with, and its module's globals) by the module's name, and its rebuild
    imports that module for the globals. The demo's kernels hold 68 environments of
    ``numba.np.arrayobj`` (numba's array code compiled into them), whose import (with the
    string, slicing and sorting modules it imports) took 45 ms of a warm render. Only
    object-mode code reads an environment's globals (``numba.core.pylowering``); nopython
    code reads its constants. So while a kernel loads, the environment of a ``numba.*``
    module not yet imported gets globals holding only the module's ``__name__``, which is
    what numba pickles it by, and its constants; other environments are rebuilt as numba
    rebuilds them."""
    numba_rebuild = _numba_function("numba.core.environment", "_rebuild_env",
                                    _IMPORT_FOR_GLOBALS, ("lookup_environment", "Environment"))
    if numba_rebuild is None:
        return False
    if getattr(numba_rebuild, "_spectrashade", False):
        return True
    environment = sys.modules["numba.core.environment"]
    Environment = environment.Environment

    def _rebuild_env(modname, consts, env_name):
        if not (_lean_load[0] and isinstance(modname, str) and modname.startswith("numba.")
                and modname not in sys.modules):
            return numba_rebuild(modname, consts, env_name)
        env = environment.lookup_environment(env_name)
        if env is not None:
            return env
        env = Environment({"__name__": modname})
        env.consts[:] = consts
        env.env_name = env_name
        Environment._memo[env_name] = env
        return env

    # pickled by reference as numba's (an Environment's __reduce__ names the module's function)
    _rebuild_env.__module__, _rebuild_env.__qualname__ = environment.__name__, "_rebuild_env"
    _rebuild_env._spectrashade = True
    _rebuild_env._numba_original = numba_rebuild
    environment._rebuild_env = _rebuild_env
    return True


_COMPILE_RUNTIME = ("ir_mod, library = create_nrt_module(ctx)\n\n"
                    "    library.add_ir_module(ir_mod)\n    library.finalize()")
_runtime_from_cache = [False]  # whether this process's runtime functions were loaded


def cached_runtime() -> bool:
    """Keep the machine code of numba's runtime functions in a file next to the kernels'
    cache and load it from there; True if done (numba 0.60–0.69 whose
    ``numba.core.runtime.nrtdynmod.compile_nrt_functions`` has the expected text).

    Why: every process that starts numba's runtime (``rtsys.initialize``, before its first
    kernel) builds the LLVM module of the reference-count and memory functions
    (``NRT_incref``, ``NRT_decref``, ``NRT_MemInfo_data_fast``, …) and compiles it: 27 ms
    of the first kernel load of a warm render. The module depends only on numba, llvmlite,
    the CPU (numba's ``magic_tuple``: triple, CPU name, features) and numba's optimisation
    and NRT debug settings, which name the file (:func:`_runtime_file`). It is loaded as
    numba loads a cached kernel (``unserialize_library``, with :func:`lazy_linking_modules`'
    symbols and bitcode); a missing, unreadable or foreign file is replaced by the module
    compiled as numba compiles it (with its machine code kept), and a folder that cannot be
    written leaves it at that."""
    numba_compile = _numba_function("numba.core.runtime.nrtdynmod", "compile_nrt_functions",
                                    _COMPILE_RUNTIME, ("create_nrt_module",))
    if numba_compile is None:
        return False
    if getattr(numba_compile, "_spectrashade", False):
        return True
    nrtdynmod = sys.modules["numba.core.runtime.nrtdynmod"]

    def compile_nrt_functions(ctx):
        path, key = _runtime_file(ctx)
        library = _load_runtime(ctx, path, key) if path else None
        if library is not None:
            _runtime_from_cache[0] = True
            return library
        ir_mod, library = nrtdynmod.create_nrt_module(ctx)
        library.enable_object_caching()  # so that its machine code can be written
        library.add_ir_module(ir_mod)
        library.finalize()
        if path:
            _save_runtime(path, key, library)
        return library

    compile_nrt_functions._spectrashade = True
    compile_nrt_functions._numba_original = numba_compile
    nrtdynmod.compile_nrt_functions = compile_nrt_functions
    return True


def _runtime_file(ctx) -> tuple[str | None, str]:
    """The file of :func:`cached_runtime` (in the kernels' numba cache folder) and the key it
    must hold; (None, key) when the folder cannot be told."""
    import hashlib

    import llvmlite
    import numba
    from numba.core import config

    key = repr(("numba runtime", numba.__version__, llvmlite.__version__,
                ctx.codegen().magic_tuple(), str(config.OPT), config.DEBUG_NRT,
                config.DEBUG_NRT_STACK_LIMIT, config.MACHINE_BITS, sys.version_info[:2]))
    try:
        from .kernels import kernel

        folder = kernel("raster.camera_coordinates")._cache._cache_path
    except Exception:  # noqa: BLE001 - no kernel cache to keep it in: numba compiles it
        return None, key
    name = hashlib.sha256(key.encode()).hexdigest()[:16]
    return os.path.join(folder, f"numba-runtime-{name}.nbo"), key


def _load_runtime(ctx, path: str, key: str):
    """The runtime library stored at ``path`` under ``key``, loaded; None if there is none."""
    import pickle

    try:
        with open(path, "rb") as f:
            stored = pickle.load(f)
        if stored["key"] != key:
            return None
        name, kind, (object_code, bitcode) = stored["state"]
    except Exception:  # noqa: BLE001 - missing, truncated or foreign: compiled and written again
        return None
    if kind != "object" or not isinstance(object_code, bytes) or not isinstance(bitcode, bytes):
        return None
    lean = _lean_load[0]
    _lean_load[0] = True  # loaded as the kernels are: symbols from the ELF, bitcode unparsed
    try:
        return ctx.codegen().unserialize_library((name, kind, (object_code, bitcode)))
    finally:
        _lean_load[0] = lean


def _save_runtime(path: str, key: str, library) -> None:
    """Write the compiled runtime library to ``path`` (:func:`replace_cache_file`); nothing if
    it cannot be."""
    import pickle

    try:
        state = library.serialize_using_object_code()
    except Exception:  # noqa: BLE001 - no machine code to keep: the next process compiles it
        return
    replace_cache_file(path, pickle.dumps({"key": key, "state": state},
                                          protocol=pickle.HIGHEST_PROTOCOL))


def replace_cache_file(path: str, data: bytes) -> bool:
    """Write ``data`` to the cache file ``path`` through a temporary file in its folder and a
    rename, so that a concurrent reader sees the old file or the new one, never part of one;
    mode 0o666 less the umask, as numba's own cache files (mkstemp's 0o600 would lock other
    users out of a shared cache). False, and nothing left behind, if the folder cannot be
    written. (Outputs, which must also survive a crash, go through
    ``engine.output.atomic.atomic_write``, which syncs them to disk first.)"""
    tmp = f"{path}.{os.getpid()}-{os.urandom(4).hex()}.tmp"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    except OSError:
        return False
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        return False
    return True


def elf_defined_symbols(object_code: bytes) -> set[str] | None:
    """The names of the symbols ``object_code`` (a 64-bit little-endian ELF relocatable
    object, as LLVM emits on x86-64 and AArch64 Linux) defines: the entries of its symbol
    tables with a section (``st_shndx`` ≠ 0) and a name, other than section and file
    symbols. None for anything else."""
    import struct

    if len(object_code) < 64 or object_code[:4] != b"\x7fELF" or object_code[4:6] != b"\x02\x01":
        return None
    try:
        (sh_offset,) = struct.unpack_from("<Q", object_code, 0x28)
        sh_size, sh_count = struct.unpack_from("<HH", object_code, 0x3A)
        sections = [struct.unpack_from("<IIQQQQIIQQ", object_code, sh_offset + i * sh_size)
                    for i in range(sh_count)]
        names = set()
        for _, kind, _, _, offset, size, link, _, _, entry_size in sections:
            if kind != 2 or entry_size == 0:  # SHT_SYMTAB
                continue
            strings = sections[link][4]
            for k in range(size // entry_size):
                name, info, _, section, _, _ = struct.unpack_from("<IBBHQQ", object_code,
                                                                  offset + k * entry_size)
                if section == 0 or name == 0 or (info & 0xF) in (3, 4):  # STT_SECTION, STT_FILE
                    continue
                start = strings + name
                names.add(object_code[start:object_code.index(b"\0", start)].decode())
    except (struct.error, ValueError, IndexError, UnicodeDecodeError):
        return None
    return names


def _function_source(function) -> str:
    """The source lines of ``function``, from its code object's first line to its last
    statement's; "" when they cannot be read. (Every process that imports the kernels runs
    this: inspect.getsource, which tokenises the file to find the end, took 6-14 ms against
    2 ms.)"""
    import linecache
    import textwrap

    code = getattr(function, "__code__", None)
    if code is None:
        return ""
    last = max((line for _, _, line in code.co_lines() if line is not None), default=0)
    return textwrap.dedent("".join(linecache.getlines(code.co_filename)
                                   [code.co_firstlineno - 1:last]))


def load_alone(name: str):
    """Load the extension module ``name`` (``top.sub.module``) into ``sys.modules`` without
    importing the package ``top.sub`` (``top`` is imported); returns the module, or None when
    the package or the module is imported already, or the module is not an extension module
    found in the package's folder."""
    parent = name.rpartition(".")[0]
    if not parent or name in sys.modules or parent in sys.modules:
        return None
    try:
        top = __import__(parent.split(".")[0])
        folder = os.path.join(os.path.dirname(top.__file__), *parent.split(".")[1:])
        spec = importlib.machinery.PathFinder.find_spec(name, [folder])
        if spec is None or not isinstance(spec.loader, importlib.machinery.ExtensionFileLoader):
            return None
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    except Exception:  # any surprise (no scipy, another layout): numba imports it its own way
        sys.modules.pop(name, None)
        return None
    return module


def faster_flag_comparison() -> bool:
    """Make numba's compile flags (``numba.core.targetconfig.TargetConfig``) compare equal and
    hash without building a dict of every option; True if done (numba 0.60–0.69, whose class
    this was checked against), False otherwise.

    Why: typing a call looks up each ``@overload`` template's implementation cache, whose key
    holds the current flags, and ``TargetConfig.__hash__`` is a hash of the option *names*
    (the same for every instance), so every lookup compares flags with ``__eq__``, which
    builds ``values()`` (about 50 property reads) for both sides. Compiling the demo's
    kernels on an empty cache made 120 k such comparisons and 54 k hashes: 4–5 s of 31 s of
    CPU (one process, one thread), which this saves.

    The replacements give the same answers. The hash is computed from ``options`` as before
    (``values()``' keys are ``options``' keys), without the property reads. Equality: an
    option reads ``_values.get(name, option.default)``, so two instances of one class are
    equal when their ``_values`` are, and otherwise when every option set in either reads
    the same on both (the others read their default on both); anything else (another class,
    an unknown key) goes to numba's own ``__eq__``. tests/test_startup.py checks both
    against numba's on the flags of real compiles."""
    TargetConfig = _numba_class("numba.core.targetconfig", "TargetConfig", ())
    if TargetConfig is None:
        return False
    if getattr(TargetConfig.__eq__, "_spectrashade", False):
        return True
    numba_eq = TargetConfig.__eq__

    def __eq__(self, other):
        if self is other:
            return True
        if not isinstance(other, TargetConfig) or self.options is not other.options:
            return numba_eq(self, other)
        mine, theirs = self._values, other._values
        if mine == theirs:
            return True
        for name in mine.keys() | theirs.keys():
            option = self.options.get(name)
            if option is None:
                return numba_eq(self, other)
            if mine.get(name, option.default) != theirs.get(name, option.default):
                return False
        return True

    def __hash__(self):
        return hash(tuple(sorted(self.options)))

    __eq__._spectrashade = True
    TargetConfig.__eq__ = __eq__
    TargetConfig.__hash__ = __hash__
    return True


def _numba_class(module: str, name: str, attributes: tuple[str, ...]):
    """numba's class ``name`` of ``module`` when numba is installed, is a version the patches
    here were checked against (:func:`_checked_numba`) and the class has ``attributes``;
    None otherwise."""
    try:
        import numba

        cls = getattr(importlib.import_module(module), name, None)
    except ImportError:
        return None
    if not _checked_numba(numba) or cls is None or not all(hasattr(cls, a) for a in attributes):
        return None
    return cls


def _numba_function(module: str, name: str, text: str, attributes: tuple[str, ...] = ()):
    """numba's function ``name`` of ``module`` when numba is a version the patches here were
    checked against (:func:`_checked_numba`), the module has ``attributes`` and the function's
    source holds ``text``, or the function when it is already one of the patches here
    (``_spectrashade``); None otherwise."""
    try:
        found = importlib.import_module(module)
    except ImportError:
        return None
    function = getattr(found, name, None)
    if (function is None or not _checked_numba(sys.modules["numba"])
            or not all(hasattr(found, a) for a in attributes)):
        return None
    if getattr(function, "_spectrashade", False) or text in _function_source(function):
        return function
    return None


def _checked_numba(numba) -> bool:
    """Whether the installed numba is one whose internals the patches here were checked
    against (0.60–0.69)."""
    version = tuple(int(part) for part in numba.__version__.split(".")[:2] if part.isdigit())
    return (0, 60) <= version < (0, 70)


def safe_cache_writes() -> bool:
    """Make numba's cache writes (``numba.core.caching.IndexDataCacheFile``) safe for several
    processes compiling into one cache folder at once, and its reads check that a data file
    holds the specialisation its index entry names; True if done (numba 0.60–0.69, whose
    class this was checked against), False otherwise.

    Why: numba saves a new specialisation by reading the function's index, taking the first
    data file number the index does not use, writing the index and then the data, with
    nothing held between the read and the writes. Two processes saving two specialisations
    of one function at the same time (two pytest-xdist workers, ``spectrashade batch``'s
    local workers, a render and its compile-ahead worker, on a cold cache) both take the
    same number: one index entry is lost, and for a while, or for good when the writes
    interleave as index A, index B, data B, data A, the survivor names the other
    specialisation's file. A later process then loads machine code compiled for other
    argument types (as ``_face_supports``' C-contiguous and any-layout specialisations and
    ``_phong_rgb_run``'s for a literal 0 could, before each was made one), and a caller
    compiled against such a callee keeps its code. Eight processes each compiling one specialisation of one function at once left
    6–7 entries of 8 in five of six trials (tests/test_startup.py).

    The replacement ``save`` holds an exclusive ``flock`` on the cache folder from reading
    the index to writing it (POSIX; elsewhere it is not held), and writes the data before
    the index, so a process reading without the lock finds an entry only once its data file
    is whole. The replacement ``load`` treats a data file whose signature differs from the
    entry's (files left by a numba without this) as missing: numba compiles and saves it
    again. Files, names and formats are numba's own, so other numba code and other numba
    installations read and write the same cache as before."""
    cls = _numba_class("numba.core.caching", "IndexDataCacheFile", (
        "_load_index", "_save_index", "_save_data", "_data_name"))
    if cls is None:
        return False
    from numba.core.typing.templates import Signature

    if getattr(cls.save, "_spectrashade", False):
        return True
    numba_load = cls.load

    def save(self, key, data):
        with _folder_lock(self._cache_path):
            overloads = self._load_index()
            data_name = overloads.get(key)
            if data_name is None:
                existing = set(overloads.values())
                data_name = next(name for name in map(self._data_name, itertools.count(1))
                                 if name not in existing)
            self._save_data(data_name, data)
            overloads[key] = data_name
            self._save_index(overloads)

    def load(self, key):
        data = numba_load(self, key)
        # CompileResult._reduce: (library, fndesc, environment, signature, ...)
        if isinstance(data, tuple) and len(data) > 3 and isinstance(data[3], Signature) \
                and isinstance(key, tuple) and key and tuple(data[3].args) != tuple(key[0]):
            return None
        return data

    save._spectrashade = True
    cls.save = save
    cls.load = load
    return True


KERNELS_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "kernels")
"""The folder of the kernel modules (engine/kernels)."""


def kernels_in_source_tree() -> bool:
    """Whether the kernels are a source checkout's (the folder above ``engine`` holds
    pyproject.toml: a clone on ``sys.path``, or an editable install) rather than an installed
    package's."""
    return os.path.isfile(os.path.join(os.path.dirname(os.path.dirname(KERNELS_DIR)),
                                       "pyproject.toml"))


def installed_kernels_cache() -> bool:
    """Cache an installed package's kernels in numba's user-wide cache folder
    (``numba.core.caching.UserWideCacheLocator``: ``$XDG_CACHE_HOME/numba`` or
    ``~/.cache/numba``, a sub-folder per source folder), not in ``engine/kernels/__pycache__``
    beside them; a source checkout's stay beside them, and ``NUMBA_CACHE_DIR`` still wins.
    True if done (numba 0.60–0.69), False otherwise.

    Why: pip's uninstall removes the files it installed, not numba's cache files, so the
    folder ``site-packages/engine`` outlives the package, holding only those; Python then
    imports it as a namespace package ahead of a later editable install's finder (appended
    to ``sys.meta_path``), and ``engine.kernels.raster`` is not found: the README's first
    command (``pip install .``, a render) and then its second (``pip install -e``) in one
    environment broke every ``spectrashade`` run outside the checkout (pypa/pip#11835 names
    numba's cache as one cause). The tables colour-science makes are in a user cache folder
    for the same reason."""
    caching = importlib.import_module("numba.core.caching")
    impl = getattr(caching, "CacheImpl", None) or getattr(caching, "_CacheImpl", None)
    user_wide = getattr(caching, "UserWideCacheLocator", None)
    locators = getattr(impl, "_locator_classes", None)
    if user_wide is None or not isinstance(locators, list) or not _checked_numba(
            sys.modules["numba"]):
        return False
    if any(getattr(c, "_spectrashade", False) for c in locators):
        return True

    class InstalledKernelsLocator(user_wide):
        """numba's user-wide locator for the kernel modules of an installed package."""

        _spectrashade = True

        @classmethod
        def from_function(cls, py_func, py_file):
            if (os.path.dirname(os.path.abspath(py_file)) != KERNELS_DIR
                    or kernels_in_source_tree()):
                return None
            return super().from_function(py_func, py_file)

    position = 1 if locators and locators[0] is getattr(caching, "UserProvidedCacheLocator",
                                                         None) else 0
    locators.insert(position, InstalledKernelsLocator)
    return True


@contextlib.contextmanager
def _folder_lock(folder: str):
    """An exclusive ``flock`` on ``folder`` (a directory's file descriptor) while the block
    runs; nothing where ``fcntl`` is missing, the folder cannot be opened or the file system
    refuses the lock (some network file systems: ``ENOLCK``): numba then writes unlocked, as
    it always did, rather than fail the compile."""
    try:
        import fcntl

        fd = os.open(folder, os.O_RDONLY)
    except (ImportError, OSError):
        yield
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX)
        except OSError:
            pass
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock


_COPY_BLOCK = "new_block = copy.deepcopy(the_ir.blocks[block_label])"
_COPY_BLOCK_SHARED = "new_block = copy.deepcopy(the_ir.blocks[block_label], memo)"
_NEW_BLOCKS = "kernel_copy.blocks = {}"


def faster_inlining() -> bool:
    """Make numba copy a function's IR for inlining (``inline="always"``) with one
    ``copy.deepcopy`` memo for all its blocks instead of one per block; True if done (numba
    0.60–0.69 whose ``InlineWorker.inline_ir`` has the expected text), False otherwise.

    Why: numba inlines a callee by deep-copying its IR twice at every call site
    (``inline_closurecall.InlineWorker.inline_ir``'s ``copy_ir``), a block at a time. Every
    variable refers to the function's scope, which holds every variable, so each block's
    copy copies the whole scope again: the cost grows as blocks × variables. With one memo
    the scope and every shared object are copied once, and the copy is the same IR (one
    scope, as the original has; numba asserts the callee has one). Under cProfile the
    copies were 15 s of a 73 s cold render of the demo. Measured without a profiler, the
    demo's cold first run took 40.2 and 36.1 s (66 and 58 s of CPU, 39 and 35 s of it in
    the compile-ahead worker, which compiles the shading pass) against 23.8 and 20.4 s (41
    and 36 s) with one memo, alternated, the PNG identical; the 64-image check set compiled
    afresh is bitwise the same.

    The method is numba's own source with that one change, compiled in its module's
    namespace; if the source is not found or not the expected text, numba is left as it
    is."""
    worker = _numba_class("numba.core.inline_closurecall", "InlineWorker", ("inline_ir",))
    if worker is None:
        return False
    module = sys.modules[worker.__module__]
    if getattr(worker.inline_ir, "_spectrashade", False):
        return True
    code = worker.inline_ir.__code__
    source = _function_source(worker.inline_ir)
    if source.count(_COPY_BLOCK) != 1 or source.count(_NEW_BLOCKS) != 1:
        return False
    lines = []
    for line in source.splitlines():
        if line.strip() == _NEW_BLOCKS:
            lines.append(line)
            line = line.replace(_NEW_BLOCKS, "memo = {}  # one memo for all the blocks")
        lines.append(line.replace(_COPY_BLOCK, _COPY_BLOCK_SHARED))
    namespace: dict = {}
    try:
        exec(compile("\n".join(lines), code.co_filename, "exec"), module.__dict__, namespace)
    except Exception:  # a surprise in numba's source: leave numba as it is
        return False
    inline_ir = namespace.get("inline_ir")
    if inline_ir is None:
        return False
    inline_ir._spectrashade = True
    inline_ir._numba_original = worker.inline_ir
    worker.inline_ir = inline_ir
    return True
