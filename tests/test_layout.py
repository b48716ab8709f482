"""The package's shape: the public API as documented, imports that flow one way, no cycles."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("replay", "diagnose")


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Every module a file imports, at the top or inside a function, with relative imports resolved."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[:len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)  # `from . import x` may name a module
    return out


def _graph() -> dict[str, set[str]]:
    files = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]
    modules = {_module_name(p): p for p in files}
    return {m: {i for i in _imports(p) if i in modules and i != m} for m, p in modules.items()}


def test_the_documented_imports_work():
    from replay import (JointLog, TruncatedLogWarning, build_windows, read_joint_log, resample,  # noqa: F401
                        split_by_run, split_by_window, stream_windows, window_log, LogWindows, MULTI_CHANNELS,
                        FUSED_CHANNELS)
    import diagnose

    for name in ("Diagnoser", "diagnose_log", "analyse_log", "run_batch"):
        assert callable(getattr(diagnose, name)), name
    assert callable(diagnose.Diagnoser.load) and callable(diagnose.Diagnoser.predict)
    with pytest.raises(AttributeError):
        diagnose.no_such_thing  # noqa: B018


def test_diagnose_reaches_replay_only_through_its_top_level():
    bad = {(m, i) for m, deps in _graph().items() if m.startswith("diagnose")
           for i in deps if i.startswith("replay.")}
    assert not bad, f"diagnose imports replay's insides: {sorted(bad)}"


def test_replay_never_imports_diagnose():
    assert not {(m, i) for m, deps in _graph().items() if m.startswith("replay") for i in deps
                if i.startswith("diagnose")}


def test_no_two_modules_import_each_other():
    graph = _graph()
    # A package's __init__ re-exports its modules; a module importing its own package's __init__ is the cycle.
    pairs = {tuple(sorted((a, b))) for a, deps in graph.items() for b in deps if a in graph.get(b, set())}
    assert not pairs, f"modules that import each other: {sorted(pairs)}"
    # and no longer cycles either (depth-first search for a back edge)
    state: dict[str, int] = {}

    def visit(m, path):
        state[m] = 1
        for d in graph[m]:
            if state.get(d) == 1:
                raise AssertionError(f"import cycle: {' -> '.join(path[path.index(d):] + [d])}")
            if d not in state:
                visit(d, path + [d])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [m])
