"""The package's import graph: no module imports itself back, the parser knows no handler."""

import ast
import subprocess
import sys
from pathlib import Path

import drake_cito

PACKAGE = Path(drake_cito.__file__).parent


def _module_name(path: Path) -> str:
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """Each module of drake_cito and the package's modules it imports anywhere in its
    text (at the top or inside a function: a lazy import is an edge too)."""
    files = {_module_name(f): f for f in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in files.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = package.split(".")[:len(package.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            else:
                continue
            edges.update(t for t in targets if t in files and t != name)
        graph[name] = edges
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_of_the_package_imports_itself_back():
    graph = _import_graph()
    assert "drake_cito.cli_parser" in graph["drake_cito.cli"]  # the graph sees imports
    assert _cycles(graph) == []


def test_the_parser_builds_without_the_commands():
    """cli_parser.build_parser alone, in a fresh interpreter: drake_cito.cli stays
    unimported (the parser names subcommands; cli.COMMANDS holds their handlers)."""
    code = ("import sys\n"
            "from drake_cito.cli_parser import build_parser\n"
            "args = build_parser(description='x').parse_args(['task', '--json'])\n"
            "assert args.command == 'task' and args.json\n"
            "print('drake_cito.cli' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd=PACKAGE.parent)
    assert out.stdout.strip() == "False"


def test_every_subcommand_has_one_handler():
    import argparse

    from drake_cito import cli
    from drake_cito.cli_parser import build_parser

    parser = build_parser(description=cli.__doc__)
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    assert set(sub.choices) == set(cli.COMMANDS)
    assert all(callable(f) for f in cli.COMMANDS.values())
