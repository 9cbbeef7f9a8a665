"""The code's shape: no module of roep imports one that imports it back, at any depth, counting the
imports inside functions too (a lazy import hides a circle, it does not remove it)."""
import ast
from pathlib import Path

from conftest import ROOT

PACKAGE = ROOT / "roep"


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _ancestors(name: str) -> set[str]:
    parts = name.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts))}


def import_graph() -> dict[str, set[str]]:
    modules = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        targets = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    base = ".".join(package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else []))
                found = [f"{base}.{alias.name}" if f"{base}.{alias.name}" in modules else base for alias in node.names]
            else:
                continue
            for target in found:
                if target in modules:
                    # importing a.b.c runs a and a.b first, except the packages this module belongs to
                    targets |= {target} | ((_ancestors(target) & set(modules)) - _ancestors(name) - {name})
        graph[name] = targets - {name}
    return graph


def cycles(graph) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, found, counter = {}, {}, [], set(), [], [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_no_module_imports_one_that_imports_it_back():
    graph = import_graph()
    assert "roep.checkpoint" in graph["roep.evaluation"] and "roep.config" in graph["roep.experiment"]
    assert cycles(graph) == []


def test_the_cycle_finder_finds_a_circle():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_command_line_checks_answer_before_torch_is_imported():
    import subprocess
    import sys

    def exit_code(code: str) -> int:  # of `code` run in a fresh interpreter, given the conf folder
        return subprocess.run([sys.executable, "-c", code, str(ROOT / "conf")], cwd=ROOT, timeout=60).returncode

    # train.py's first checks (unknown settings and choices, Hydra's composition and type errors)
    # need only the schema: a bad value is answered in well under a second, not after torch's imports
    assert exit_code("import sys, roep.cli, roep.config; sys.exit('torch' in sys.modules)") == 0
    # and validating a whole config (every choice, device=auto, env.workers) needs no torch either
    assert exit_code("import sys; from hydra import compose, initialize_config_dir; from roep.config import register, "
                     "validate; register()\nwith initialize_config_dir(sys.argv[1], version_base='1.3'):\n"
                     "    validate(compose('config', ['env.workers=auto', 'device=cpu']))\n"
                     "sys.exit('torch' in sys.modules)") == 0
    # evaluate.py's values: only the checkpoint's check imports torch, so a bad value of another is
    # answered before it
    assert exit_code("import sys; from hydra import compose, initialize_config_dir; from roep.config import register, "
                     "validate_evaluation; from roep.errors import ConfigError; register()\n"
                     "with initialize_config_dir(sys.argv[1], version_base='1.3'):\n"
                     "    cfg = compose('evaluate', ['checkpoint=README.md', 'greedy_moves=max'])\n"
                     "try:\n    validate_evaluation(cfg)\nexcept ConfigError as exc:\n"
                     "    sys.exit(3 if 'torch' in sys.modules or 'greedy_moves' not in str(exc) else 0)\n"
                     "sys.exit(4)") == 0
