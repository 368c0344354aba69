"""The longest functions of a source tree, in lines (def line to last line, docstring
and comments included), to compare two revisions:

    python benchmarks/function_lengths.py [SRC ...] [--top N]
"""

from __future__ import annotations

import argparse
import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def lengths(src: Path) -> list[tuple[int, str]]:
    """(lines, "path:qualified name") of every function and method under ``src``."""
    out: list[tuple[int, str]] = []
    for f in sorted(src.rglob("*.py")):
        tree = ast.parse(f.read_text(encoding="utf-8"))

        def visit(node: ast.AST, prefix: str, path: str = f.relative_to(src).as_posix()
                  ) -> None:
            for child in ast.iter_child_nodes(node):
                if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
                    name = f"{prefix}{child.name}"
                    end = child.end_lineno or child.lineno
                    out.append((end - child.lineno + 1,
                                f"{path}:{name}"))
                    visit(child, name + ".")
                elif isinstance(child, ast.ClassDef):
                    visit(child, f"{prefix}{child.name}.")

        visit(tree, "")
    return sorted(out, reverse=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    ap.add_argument("src", nargs="*", default=[str(ROOT / "src" / "nsmc")])
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--under", default="", help="only files whose path starts with this")
    a = ap.parse_args()
    for s in a.src:
        rows = [r for r in lengths(Path(s)) if r[1].startswith(a.under)]
        print(f"{s}: the longest {a.top} functions")
        for n, name in rows[:a.top]:
            print(f"  {n:4d}  {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
