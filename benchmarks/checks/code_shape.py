"""Code shape of the package: the longest functions, modules over the line budget, the deepest nesting.

Run `python benchmarks/checks/code_shape.py [ROOT] [--top N]` (ROOT defaults to srpl_sumo/). The budgets are
DESIGN.md's: no module over 600 lines, no function over 80 lines. Nesting counts the control-flow
blocks (if/for/while/with/try/match) that enclose a statement inside one function; an `elif` counts as
a branch of its `if`, not as a block inside it.
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

MODULE_LINES = 600
FUNCTION_LINES = 80
_BLOCKS = (ast.If, ast.For, ast.AsyncFor, ast.While, ast.With, ast.AsyncWith, ast.Try, ast.Match)
if sys.version_info >= (3, 11):
    _BLOCKS += (ast.TryStar,)
_FUNCS = (ast.FunctionDef, ast.AsyncFunctionDef)


def _depth(node: ast.AST, level: int = 0) -> int:
    """Deepest block nesting at or below `node`, `level` blocks enclosing it; nested functions and classes
    count on their own, and an `elif` is a branch of its `if`, not a block inside it."""
    if isinstance(node, (*_FUNCS, ast.ClassDef, ast.Lambda)):
        return level
    if not isinstance(node, _BLOCKS):
        return max([level] + [_depth(c, level) for c in ast.iter_child_nodes(node)])
    inner = level + 1
    if not isinstance(node, ast.If):
        return max([inner] + [_depth(c, inner) for c in ast.iter_child_nodes(node)])
    deepest = max([inner, _depth(node.test, inner)] + [_depth(c, inner) for c in node.body])
    if len(node.orelse) == 1 and isinstance(node.orelse[0], ast.If):
        return max(deepest, _depth(node.orelse[0], level))
    return max([deepest] + [_depth(c, inner) for c in node.orelse])


def _functions(tree: ast.AST, prefix: str = ""):
    """(qualified name, node) of every function, methods and nested functions included."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, _FUNCS):
            yield prefix + node.name, node
            yield from _functions(node, prefix + node.name + ".")
        elif isinstance(node, ast.ClassDef):
            yield from _functions(node, prefix + node.name + ".")


def measure(root: Path) -> tuple[list[tuple[int, str]], list[tuple[int, str]], list[tuple[int, str]]]:
    """Per function (lines, where), per module (lines, path), per function (nesting, where)."""
    funcs, modules, nesting = [], [], []
    for path in sorted(root.rglob("*.py")):
        text = path.read_text(encoding="utf-8")
        rel = path.relative_to(root.parent).as_posix()
        modules.append((len(text.splitlines()), rel))
        for name, node in _functions(ast.parse(text, filename=str(path))):
            where = f"{rel}:{node.lineno} {name}"
            funcs.append((node.end_lineno - node.lineno + 1, where))
            nesting.append((max([0] + [_depth(c) for c in node.body]), where))
    return funcs, modules, nesting


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("root", nargs="?", default=str(Path(__file__).resolve().parents[2] / "srpl_sumo"))
    ap.add_argument("--top", type=int, default=10, help="rows per table")
    args = ap.parse_args(argv)
    funcs, modules, nesting = measure(Path(args.root).resolve())
    over_f = sum(n > FUNCTION_LINES for n, _ in funcs)
    over_m = [(n, p) for n, p in sorted(modules, reverse=True) if n > MODULE_LINES]
    print(f"{len(modules)} modules, {len(funcs)} functions; over {FUNCTION_LINES} lines: {over_f} functions, "
          f"over {MODULE_LINES} lines: {len(over_m)} modules")
    print("\nlongest functions (lines)")
    for n, where in sorted(funcs, key=lambda r: (-r[0], r[1]))[: args.top]:
        print(f"{n:6d}  {where}")
    print(f"\nmodules over {MODULE_LINES} lines")
    for n, p in over_m or [(0, "(none)")]:
        print(f"{n:6d}  {p}")
    print("\ndeepest nesting (blocks)")
    for n, where in sorted(nesting, key=lambda r: (-r[0], r[1]))[: args.top]:
        print(f"{n:6d}  {where}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
