"""Code digests: which source a result depends on, so a run made by other code is never reused silently.

A run's code is the closure of its root modules' imports (imports inside functions included) within the
result code: ``methods.*`` and the harness modules that train, predict, score or read data
(:data:`RESULT_PACKAGES`). Modules outside it (tracking, configs, the CLI, figures, the renderer) cannot
change a run's numbers for the same data and config (datasets are checked by their own record and digest).

- ``from pkg import name`` follows the module that defines ``name`` (through the package's ``__init__``
  re-exports), not the whole package, and counts the ``__init__`` files themselves (they run on import).
- Each module counts by its syntax tree without docstrings, so comments, docstrings and formatting never
  make a run stale; a module that declares ``RESULT_VERSION = <int or str>`` counts by that value instead
  (bump it when a change matters, leave it when it does not).
- ``exclude`` leaves modules out: a network run depends on its own method's module, not on the sibling
  methods' (`benchmark.network_run.spec`).
"""

from __future__ import annotations

import ast
import functools
import hashlib
from collections.abc import Iterable
from pathlib import Path

from benchmark.core.config import REPO_ROOT

__all__ = ["RESULT_PACKAGES", "code_digest", "module_closure", "target_module", "set_source_root"]

_ROOT = [REPO_ROOT]  # where module names are looked up (tests point it at a scratch tree)


def set_source_root(root: Path) -> None:
    """Look modules up under ``root`` from now on (default: the checkout) and forget what was read."""
    _ROOT[0] = Path(root)
    for cached in (_file, _tree, _reexports, _imports, _module_digest):
        cached.cache_clear()


RESULT_PACKAGES = (
    "methods",
    "benchmark.network_run.train",
    "benchmark.network_run.shared",
    "benchmark.loaders.predictions",
    "benchmark.network_run.topdown",
    "benchmark.network_run.scoring",
    "benchmark.network_run.spec",
    "benchmark.smooth",
    "benchmark.evaluation",
    "benchmark.loaders",
    "benchmark.ablations",
)


def _is_result_code(name: str) -> bool:
    return any(name == p or name.startswith(p + ".") for p in RESULT_PACKAGES)


@functools.cache
def _file(name: str) -> Path | None:
    base = _ROOT[0].joinpath(*name.split("."))
    for path in (base.with_suffix(".py"), base / "__init__.py"):
        if path.is_file():
            return path
    return None


@functools.cache
def _tree(name: str) -> ast.Module:
    return ast.parse(_file(name).read_text(encoding="utf-8"))


def _absolute(name: str, node: ast.ImportFrom) -> str:
    if not node.level:
        return node.module or ""
    package = name if _file(name).name == "__init__.py" else name.rpartition(".")[0]
    for _ in range(node.level - 1):
        package = package.rpartition(".")[0]
    return f"{package}.{node.module}" if node.module else package


@functools.cache
def _reexports(package: str) -> dict[str, str]:
    """``{name: module it comes from}`` of a package ``__init__``'s ``from X import name`` lines."""
    out = {}
    for node in ast.walk(_tree(package)):
        if isinstance(node, ast.ImportFrom):
            source = _absolute(package, node)
            for alias in node.names:
                out[alias.asname or alias.name] = source
    return out


def _resolve(module: str, name: str | None, seen: frozenset = frozenset()) -> str:
    """The module that ``from module import name`` really reads (``name`` may itself be a submodule)."""
    if name is not None and _file(f"{module}.{name}") is not None:
        return f"{module}.{name}"
    path = _file(module)
    if name is None or path is None or path.name != "__init__.py" or module in seen:
        return module
    source = _reexports(module).get(name)
    return _resolve(source, name, seen | {module}) if source and _file(source) else module


def _parents(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:i]) for i in range(1, len(parts))]


@functools.cache
def _imports(name: str) -> tuple[str, ...]:
    out: list[str] = []
    for node in ast.walk(_tree(name)):
        if isinstance(node, ast.Import):
            out += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            module = _absolute(name, node)
            out += [_resolve(module, alias.name) for alias in node.names]
    return tuple(out)


def module_closure(roots: Iterable[str], exclude: Iterable[str] = ()) -> list[str]:
    """The result-code modules ``roots`` import, transitively, plus the package ``__init__`` files on the
    way (counted, not followed), without ``exclude``; sorted."""
    exclude = set(exclude)
    todo, seen, inits = list(roots), set(), set()
    while todo:
        name = todo.pop()
        if name in seen or name in exclude or not _is_result_code(name) or _file(name) is None:
            continue
        seen.add(name)
        inits.update(p for p in _parents(name) if _is_result_code(p) and _file(p) is not None)
        if _file(name).name == "__init__.py" and name not in roots:
            continue  # a package imported as a whole: its own file counts, its re-exports are resolved above
        todo.extend(_imports(name))
    return sorted(seen | inits)


@functools.cache
def _module_digest(name: str) -> str:
    tree = ast.parse(_file(name).read_text(encoding="utf-8"))  # its own copy: docstrings are cut below
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "RESULT_VERSION" for t in node.targets):
            return f"version:{ast.literal_eval(node.value)}"
    for node in ast.walk(tree):  # docstrings are not code
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            if isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                node.body = body[1:] or [ast.Pass()]
    return hashlib.sha256(ast.dump(tree, include_attributes=False).encode()).hexdigest()


def code_digest(roots: Iterable[str], exclude: Iterable[str] = ()) -> str:
    """A 16-hex-digit digest of the code a run made of ``roots`` depends on (see the module docstring)."""
    parts = [f"{name}={_module_digest(name)}" for name in module_closure(roots, exclude)]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


def target_module(target: str) -> str:
    """The module that defines a ``_target_`` (``methods.postprocess.eks_linear`` → ``...linear_eks``)."""
    module, _, name = str(target).rpartition(".")
    return _resolve(module, name)
