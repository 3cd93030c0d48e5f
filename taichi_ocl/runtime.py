"""Taichi runtime initialisation: called by entry points, never at import."""

import atexit
import contextlib
import io
import logging
import os
import time

from ._taichi import ti

BANNER_VARIABLE = "ENABLE_TAICHI_HEADER_PRINT"  #: read by taichi when it is imported

log = logging.getLogger(__name__)
_initialised = False
_threads = 1

#: the offline cache's size limit. Taichi's default, 100 MiB, holds about 80 step kernels
#: (1.3 MB each): a few cases' variants and the test suite overflow it, and then every process
#: that ends deletes the least recently used quarter, so kernels compile again and again (a
#: warm suite went from about 4 to 8 minutes and more, measured). One GiB keeps them.
CACHE_LIMIT_BYTES = 1 << 30


def init(threads: int | None = None, offline_cache: bool = True) -> None:
    """Start Taichi on the CPU in float64 (once per process)."""
    global _initialised, _threads
    if _initialised:
        return
    if os.environ.get("TAICHI_OCL_FULL_DEBUG_INFO", "") in ("", "0"):
        _lean_front_end()
    # Taichi's advanced (IR-level) optimisation triples the compile time of the step kernel
    # (10.5 s -> 3.1 s measured) without changing its speed: LLVM still optimises.
    # No fast math: with it LLVM fuses and reassociates sums as the code around them allows,
    # so the same product rounded differently in a kernel of lanes than in a one-lane one
    # (batched lanes no longer equal separate runs bit for bit, once the products skip their
    # zero entries). IEEE arithmetic makes every kernel compute what the source says; the
    # step measured 5-10 % faster without it, side by side (docs/performance.md).
    kwargs = {"arch": ti.cpu, "default_fp": ti.f64, "default_ip": ti.i32,
              "log_level": ti.WARN, "offline_cache": offline_cache,
              "advanced_optimization": False, "fast_math": False,
              "offline_cache_max_size_of_files": CACHE_LIMIT_BYTES}
    if threads:
        kwargs["cpu_max_num_threads"] = threads
    if offline_cache:
        cache = os.environ.get("TI_OFFLINE_CACHE_FILE_PATH") \
            or ti.lang.impl.default_cfg().offline_cache_file_path
        with _cache_turn(cache):
            _remove_stale_lock(cache)
        atexit.register(_save_kernels_in_turn, cache)
    if banner_hidden():  # Taichi prints "[Taichi] Starting on arch=..." itself
        with contextlib.redirect_stdout(io.StringIO()):
            ti.init(**kwargs)
    else:
        ti.init(**kwargs)
    if offline_cache:
        with _cache_turn(cache):
            _nothing()  # Taichi reads its cache's index at its first kernel: in our turn
    _threads = threads or os.cpu_count() or 1
    _initialised = True
    log.debug("taichi initialised: %s", kwargs)


@ti.kernel
def _nothing():
    """Taichi reads its offline cache's index (under its own lock, given up after 0.25 s: it
    then warns "Lock ... failed. Please run 'ti cache clean'" and compiles every kernel again)
    when it compiles or loads its first kernel. Called in this process's turn at the cache
    (``_cache_turn``), the read never meets another taichi-ocl process writing the cache as it
    ends (a sweep's workers printed that warning: a newcomer's trial)."""


#: Taichi's offline-cache lock file, and the age beyond which no live process holds it
#: (Taichi holds it while it reads or writes the cache's index: well under a second)
TAICHI_CACHE_LOCK, STALE_LOCK_S = "ticache.lock", 60.0


@contextlib.contextmanager
def _cache_turn(cache: str):
    """This process's turn at the offline cache among taichi-ocl processes (an advisory lock
    of ours beside Taichi's; nothing where ``fcntl`` is missing)."""
    try:
        import fcntl
    except ImportError:  # not POSIX: Taichi's own lock only
        yield
        return
    try:
        os.makedirs(cache, exist_ok=True)
        fh = open(os.path.join(cache, "taichi_ocl.lock"), "a")  # noqa: SIM115 (held to the end)
    except OSError:
        yield
        return
    with fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        yield


def _remove_stale_lock(cache: str) -> None:
    """Taichi locks its cache by creating a file and gives up after 0.25 s if it exists; a
    process killed while holding it leaves the file, and from then on every process compiles
    all its kernels and saves none ("Lock ... failed", seen here). An old lock is removed."""
    path = os.path.join(cache, TAICHI_CACHE_LOCK)
    try:
        age = time.time() - os.path.getmtime(path)
    except OSError:
        return
    if age > STALE_LOCK_S:
        with contextlib.suppress(OSError):
            os.remove(path)
            log.warning("removed a stale lock of Taichi's offline cache (%s, %.0f s old)", path,
                        age)


def _save_kernels_in_turn(cache: str) -> None:
    """At exit: Taichi writes what it compiled to the cache under its lock, and drops it if
    another process holds the lock (processes that end together: a sweep's workers, test
    processes). taichi-ocl processes take turns."""
    with _cache_turn(cache):
        ti.reset()


def _lean_front_end() -> None:
    """Make Taichi's Python front end cheaper; it runs in every process, even when the offline
    cache holds the compiled kernels (Taichi 1.7 hashes the IR the front end builds).

    Two things cost half of the front end's 1.8 s for the step kernel (measured): the position
    text of every AST node (Taichi renders the source line with a caret under the node, for
    the message of a compile error, on every node whether or not an error comes), and reading
    every ``ti.func``'s source again at each of its call sites. Here a node's position is its
    file, line and function (an error still says where), and a function's source lines are read
    and parsed once per process (``_parse_once``). None of it is part of the cache key, so the
    cache still hits. Set ``TAICHI_OCL_FULL_DEBUG_INFO=1`` for Taichi's own behaviour.
    """
    import functools

    from taichi.lang import kernel_impl
    from taichi.lang.ast import ast_transformer_utils

    context = getattr(ast_transformer_utils, "ASTTransformerContext", None)
    if context is None or not hasattr(kernel_impl, "getsourcelines"):
        log.debug("Taichi %s: front-end shortcuts not applied", ti.__version__)
        return

    def position(self, node) -> str:
        return (f'File "{self.file}", line {node.lineno + self.lineno_offset}, '
                f"in {self.func.func.__name__}:\n")

    context.get_pos_info = position
    read = kernel_impl.getsourcelines
    cached = functools.lru_cache(maxsize=None)(lambda func: read(func))

    def source_lines(func):
        lines, start = cached(func)
        return list(lines), start

    kernel_impl.getsourcelines = source_lines
    _parse_once(kernel_impl)
    _position_per_statement(ast_transformer_utils)
    _integer_limits_once()


def _integer_limits_once() -> None:
    """An integer literal's range test asked numpy for ``np.iinfo`` of its type at each of the
    step kernel's 4 948 constants (Taichi 1.7, ``expr._check_in_range`` and
    ``_clamp_unsigned_to_range``): the limits are read once per type instead, the same tests on
    the same numbers. 0.95 of the front end's time (paired medians of eight rebuilds of the
    EN 50318 step kernel, docs/performance.md)."""
    import functools

    import numpy as np
    from taichi.lang import expr

    if not all(hasattr(expr, n) for n in ("_check_in_range", "_clamp_unsigned_to_range")):
        return

    @functools.cache
    def limits(npty) -> tuple[int, int, int]:
        info = np.iinfo(npty)
        return int(info.min), int(info.max), int(info.bits)

    def check_in_range(npty, val):
        lo, hi, _ = limits(npty)
        return lo <= val <= hi

    def clamp_unsigned_to_range(npty, val):
        lo, hi, bits = limits(npty)
        if lo <= val <= hi:
            return val
        cap = 1 << bits
        assert 0 <= val < cap
        return val - cap

    expr._check_in_range = check_in_range
    expr._clamp_unsigned_to_range = clamp_unsigned_to_range


def _parse_once(kernel_impl) -> None:
    """Parse every inlined ``ti.func`` once per process, not at each of its call sites.

    Taichi 1.7 re-wraps the source lines and parses them again for every call it inlines (678
    calls for the EN 50318 case's kernels: about a third of the front end's CPU time, measured).
    The tree is reused: the front end writes only a node's ``ptr`` (the expression it built,
    always built before it is read) and, on an attribute, ``caller`` (only for a matrix
    method: cleared before each reuse). A function whose tree is being transformed (a call of
    itself, directly or not) gets a fresh tree, as Taichi does it. Kernels and real functions
    (whose parameters the front end removes from the tree) are parsed as Taichi does.
    """
    import ast
    import inspect
    import textwrap

    from taichi.lang.ast.ast_transformer_utils import ASTTransformerContext

    taichis = getattr(kernel_impl, "_get_tree_and_ctx", None)
    transform = getattr(kernel_impl, "transform_tree", None)
    expected = ["self", "excluded_parameters", "is_kernel", "arg_features", "args", "ast_builder",
                "is_real_function"]
    if taichis is None or transform is None \
            or list(inspect.signature(taichis).parameters) != expected \
            or not all(hasattr(kernel_impl, n) for n in ("_get_global_vars", "getsourcefile")):
        log.debug("Taichi %s: functions parsed at every call site", ti.__version__)
        return
    parsed: dict = {}  # function -> (file, source lines, first line, tree, its attribute nodes)
    busy: set[int] = set()  # the trees being transformed now

    def parse(func):
        src, start = kernel_impl.getsourcelines(func)
        src = [textwrap.fill(line, tabsize=4, width=9999) for line in src]
        tree = ast.parse(textwrap.dedent("\n".join(src)))
        tree.body[0].decorator_list = []
        attributes = [n for n in ast.walk(tree) if isinstance(n, ast.Attribute)]
        return kernel_impl.getsourcefile(func), src, start, tree, attributes

    def tree_and_ctx(self, excluded_parameters=(), is_kernel=True, arg_features=None, args=None,
                     ast_builder=None, is_real_function=False):
        if is_kernel or is_real_function:
            return taichis(self, excluded_parameters, is_kernel, arg_features, args, ast_builder,
                           is_real_function)
        entry = parsed.get(self.func)
        if entry is None:
            entry = parsed[self.func] = parse(self.func)
        elif id(entry[3]) in busy:  # called inside its own transformation: a tree of its own
            entry = parse(self.func)
        else:
            for node in entry[4]:
                node.__dict__.pop("caller", None)
        file, src, start, tree, _ = entry
        return tree, ASTTransformerContext(
            excluded_parameters=excluded_parameters, is_kernel=False, func=self,
            arg_features=arg_features, global_vars=kernel_impl._get_global_vars(self.func),
            argument_data=args, src=src, start_lineno=start, file=file, ast_builder=ast_builder,
            is_real_function=False)

    def transform_tree(tree, ctx):
        busy.add(id(tree))
        try:
            return transform(tree, ctx)
        finally:
            busy.discard(id(tree))

    kernel_impl._get_tree_and_ctx = tree_and_ctx
    kernel_impl.transform_tree = transform_tree


def _position_per_statement(ast_transformer_utils) -> None:
    """Give the C++ side a node's position for statements only, not for every expression.

    Taichi 1.7's front end pushes each node's position (file, line) on a stack around its
    building, for the debug information of the statements the C++ side makes from it; most
    nodes are expressions (about 85 % of the step kernel's 43 000), and every one of them got
    its position rendered and pushed and popped. An expression's position is now its
    statement's, which it stands in (same file and line); an error raised while building a
    node still names the node's own line, as in Taichi. Not part of the cache key (the key
    hashes the IR, not its debug information). About a fifth of the step kernel's front end
    (0.72 -> 0.59 s, measured in one process, alternating)."""
    import ast
    import inspect
    import traceback

    from taichi.lang import impl
    from taichi.lang.exception import TaichiCompilationError, TaichiSyntaxError, handle_exception_from_cpp

    builder = ast_transformer_utils.Builder
    try:
        source = inspect.getsource(builder.__call__)
    except (OSError, TypeError):
        source = ""
    if "src_info_guard(info)" not in source or "ctx.raised = True" not in source:
        log.debug("Taichi %s: every node's position kept", ti.__version__)
        return
    methods: dict = {}  # node class -> the builder's method (as Taichi looks it up, once)
    statement, expression = ast.stmt, ast.expr

    def build(self, ctx, node):
        kind = node.__class__
        method = methods.get(kind)
        if method is None:
            method = methods[kind] = getattr(self, "build_" + kind.__name__, None)
        try:
            if method is None:
                raise TaichiSyntaxError(f'Unsupported node "{kind.__name__}"')
            if not isinstance(node, statement):
                return method(ctx, node)
            stack = impl.get_runtime().src_info_stack
            stack.append(ctx.get_pos_info(node))
            try:
                return method(ctx, node)
            finally:
                stack.pop()
        except Exception as e:  # Taichi's own handling, unchanged
            if impl.get_runtime().print_full_traceback:
                raise e
            if ctx.raised or not isinstance(node, (statement, expression)):
                raise e.with_traceback(None)  # noqa: B904 (as Taichi raises it)
            ctx.raised = True
            e = handle_exception_from_cpp(e)
            if not isinstance(e, TaichiCompilationError):
                msg = ctx.get_pos_info(node) + traceback.format_exc()
                raise TaichiCompilationError(msg) from None
            msg = ctx.get_pos_info(node) + str(e)
            raise type(e)(msg) from None

    builder.__call__ = build


def banner_hidden() -> bool:
    """Taichi's own switch for its header at import (``ENABLE_TAICHI_HEADER_PRINT=0``, set by
    ``taichi-ocl -q``) also hides its start-up line."""
    return os.environ.get(BANNER_VARIABLE, "True").lower() in ("false", "0", "f")


def threads() -> int:
    """CPU threads of the Taichi runtime (1 before it is started)."""
    return _threads if _initialised else 1


def reset() -> None:
    global _initialised
    ti.reset()
    _initialised = False
