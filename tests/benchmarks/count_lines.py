"""Line counts of drakevs/core + drakevs/batch.py at a git revision: all lines (`wc -l`) and code lines.

Run: python tests/benchmarks/count_lines.py [REV ...]   (default: HEAD)
     python tests/benchmarks/count_lines.py --definitions [REV]   (the code lines of each top-level definition)

A code line holds a token other than a comment and is not part of a docstring (a string that is the first
statement of a module, class or function): `wc -l` counts blank lines, comments and docstrings besides.
Nothing here is used by the package.
"""
from __future__ import annotations

import ast
import io
import subprocess
import sys
import tokenize

_SKIPPED = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT, tokenize.ENDMARKER}


def code_lines(source: str) -> int:
    return len(code_line_numbers(source))


def code_line_numbers(source: str) -> set[int]:
    docstrings = set()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and node.body:
            first = node.body[0]
            if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant) \
                    and isinstance(first.value.value, str):
                docstrings.update(range(first.lineno, first.end_lineno + 1))
    lines = set()
    for token in tokenize.generate_tokens(io.StringIO(source).readline):
        if token.type not in _SKIPPED:
            lines.update(line for line in range(token.start[0], token.end[0] + 1) if line not in docstrings)
    return lines


def definitions(source: str) -> list[tuple[str, int]]:
    """(name, code lines) of each top-level function and class, in order, then "(module level)" for the rest."""
    lines = code_line_numbers(source)
    out, inside = [], set()
    for node in ast.parse(source).body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            first = min([node.lineno] + [d.lineno for d in node.decorator_list])
            span = set(range(first, node.end_lineno + 1))
            out.append((node.name, len(lines & span)))
            inside |= span
    return out + [("(module level)", len(lines - inside))]


def sources(rev: str) -> dict[str, str]:
    """{path: source} of the core modules and the batch engine at `rev`."""
    listed = subprocess.run(["git", "ls-tree", "--name-only", rev, "drakevs/core/"], capture_output=True, text=True,
                            check=True).stdout.split()
    return {path: subprocess.run(["git", "show", f"{rev}:{path}"], capture_output=True, text=True, check=True).stdout
            for path in [p for p in listed if p.endswith(".py")] + ["drakevs/batch.py"]}


def counts(rev: str) -> dict[str, tuple[int, int]]:
    """{path: (all lines, code lines)} of the core modules and the batch engine at `rev`."""
    return {path: (source.count("\n"), code_lines(source)) for path, source in sources(rev).items()}


def main():
    if sys.argv[1:2] == ["--definitions"]:
        for path, source in sources((sys.argv[2:] or ["HEAD"])[0]).items():
            for name, code in definitions(source):
                print(f"{path:32s} {name:36s} {code:5d} code")
        return
    for rev in sys.argv[1:] or ["HEAD"]:
        table = counts(rev)
        for path, (total, code) in table.items():
            print(f"{rev:10s} {path:32s} {total:5d} lines {code:5d} code")
        print(f"{rev:10s} {'total':32s} {sum(t for t, _ in table.values()):5d} lines "
              f"{sum(c for _, c in table.values()):5d} code")


if __name__ == "__main__":
    main()
