"""How readable the house is, in numbers: modules, code lines, the longest functions, functions with many
positional arguments, imports inside functions (and those without a comment saying why), and import cycles
between folders.

    python scripts/house_metrics.py [root] [--top 10]

A folder is a package directory (``benchmark/loaders``, ``methods/networks``; a package's top-level files
form the folder of the package itself). A folder cycle is a strongly connected set of two or more folders in
the graph where folder A -> folder B when any module in A imports any module in B (inside functions too).
"""

from __future__ import annotations

import argparse
import ast
from collections import defaultdict
from pathlib import Path

PACKAGES = ("benchmark", "methods", "figures")


def modules(root: Path) -> dict[str, Path]:
    """Dotted module name -> file, for every ``.py`` under the suite's packages."""
    found = {}
    for package in PACKAGES:
        for path in sorted((root / package).rglob("*.py")):
            name = ".".join(path.relative_to(root).with_suffix("").parts)
            found[name.removesuffix(".__init__")] = path
    return found


def folder_of(module: str, mods: dict[str, Path]) -> str:
    """The package directory a module's file lies in."""
    path = mods[module]
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


def imported(module: str, node: ast.AST, mods: dict[str, Path]) -> list[str]:
    """The suite's modules one import statement names."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name in mods]
    if not isinstance(node, ast.ImportFrom):
        return []
    if node.level:
        base = module.split(".")
        keep = len(base) - node.level + (1 if mods[module].name == "__init__.py" else 0)
        target = ".".join(base[:keep] + ([node.module] if node.module else []))
    else:
        target = node.module or ""
    out = []
    for alias in node.names:
        full = f"{target}.{alias.name}"
        out.append(full if full in mods else target)
    return [m for m in out if m in mods]


def strongly_connected(edges: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's components of two or more nodes."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def commented(lines: list[str], node: ast.stmt) -> bool:
    """Whether an import inside a function says why it is there: a comment on its line, or one right above the
    run of import lines it belongs to."""
    if "#" in lines[node.lineno - 1]:
        return True
    i = node.lineno - 2
    while i >= 0:
        line = lines[i].strip()
        if line.startswith("#"):
            return True
        if not (line.startswith(("from ", "import ", ")")) or line.endswith(",") or line == ""):
            return False
        i -= 1
    return False


def measure(root: Path) -> dict:
    """The house's numbers (see the module docstring)."""
    mods = modules(root)
    code_lines = 0
    lengths: list[tuple[int, str]] = []
    positional: list[tuple[int, str]] = []
    inside = 0
    uncommented: list[str] = []
    total_imports = 0
    folder_edges: dict[str, set[str]] = defaultdict(set)
    for name, path in mods.items():
        text = path.read_text(encoding="utf-8")
        code_lines += sum(1 for line in text.splitlines() if line.strip() and not line.strip().startswith("#"))
        tree = ast.parse(text)
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lengths.append((node.end_lineno - node.lineno + 1, f"{name}.{node.name}"))
                args = [a.arg for a in (*node.args.posonlyargs, *node.args.args) if a.arg not in ("self", "cls")]
                positional.append((len(args), f"{name}.{node.name}"))
        in_functions = {
            id(inner)
            for node in ast.walk(tree)
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
            for inner in ast.walk(node)
            if isinstance(inner, (ast.Import, ast.ImportFrom))
        }  # by identity: an import in a nested function counts once
        inside += len(in_functions)
        lines = text.splitlines()
        uncommented += [
            f"{path.relative_to(root)}:{node.lineno}"
            for node in ast.walk(tree)
            if id(node) in in_functions and not commented(lines, node)
        ]
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                total_imports += 1
                for target in imported(name, node, mods):
                    src, dst = folder_of(name, mods), folder_of(target, mods)
                    own_init = target == dst and src.startswith(dst + ".")  # a package's re-exports: no cycle
                    if src != dst and not own_init:
                        folder_edges[src].add(dst)
    lengths.sort(reverse=True)
    positional.sort(reverse=True)
    return {
        "modules": len(mods),
        "code_lines": code_lines,
        "longest": lengths,
        "positional": positional,
        "imports": total_imports,
        "imports_inside_functions": inside,
        "uncommented_inside": sorted(uncommented),
        "folder_cycles": strongly_connected(folder_edges),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("root", nargs="?", default=".")
    parser.add_argument("--top", type=int, default=10)
    args = parser.parse_args()
    m = measure(Path(args.root).resolve())
    print(f"modules: {m['modules']}, code lines: {m['code_lines']}")
    over = {limit: sum(n > limit for n, _ in m["longest"]) for limit in (60, 80)}
    print(f"functions over 60 lines: {over[60]}, over 80: {over[80]}")
    for n, f in m["longest"][: args.top]:
        print(f"  {n:4d} {f}")
    print(f"functions with more than 6 positional arguments: {sum(n > 6 for n, _ in m['positional'])}")
    for n, f in [p for p in m["positional"] if p[0] > 6][: args.top]:
        print(f"  {n:4d} {f}")
    print(f"imports: {m['imports']}, inside functions: {m['imports_inside_functions']}")
    print(f"imports inside functions without a comment saying why: {len(m['uncommented_inside'])}")
    for where in m["uncommented_inside"][: args.top]:
        print(f"  {where}")
    print(f"folder cycles: {len(m['folder_cycles'])}")
    for comp in m["folder_cycles"]:
        print("  " + " <-> ".join(comp))


if __name__ == "__main__":
    main()
