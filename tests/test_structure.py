"""The package's shape: short functions in sim/ and controller/, no module importing another's
private names, and no import cycles between the package's modules (read with ast, nothing run)."""
import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LAYERS = {"formulations": "vsloco.formulations", "controller": "vsloco.controller", "sim": "vsloco.sim",
          "studies": "vsloco.studies"}
MAX_FUNCTION_LINES = 60


def _modules() -> dict[str, Path]:
    """Dotted module name -> file, every module of the package (subpackages such as
    studies/experiments/ too)."""
    out = {}
    for folder, package in LAYERS.items():
        for path in sorted((ROOT / folder).rglob("*.py")):
            parts = path.relative_to(ROOT / folder).with_suffix("").parts
            if ".venv" in parts or "__pycache__" in parts:
                continue
            dotted = ".".join((package, *parts))
            out[dotted.removesuffix(".__init__")] = path
    return out


MODULES = _modules()


def _imports(path: Path) -> list[tuple[str, list[str], bool]]:
    """(imported module, names imported from it, at module level) for each vsloco import."""
    tree = ast.parse(path.read_text())
    top = set(map(id, tree.body))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("vsloco"):
            module, names = node.module, [a.name for a in node.names]
            # `from vsloco.pkg import module` imports a module, not a name
            subs = [n for n in names if f"{module}.{n}" in MODULES]
            for n in subs:
                out.append((f"{module}.{n}", [], id(node) in top))
            rest = [n for n in names if n not in subs]
            if rest or not subs:
                out.append((module, rest, id(node) in top))
        elif isinstance(node, ast.Import):
            out += [(a.name, [], id(node) in top) for a in node.names if a.name.startswith("vsloco")]
    return out


def test_no_function_in_sim_or_controller_is_over_60_lines():
    long = []
    for folder in ("sim", "controller"):
        for path in sorted((ROOT / folder).glob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    n = node.end_lineno - node.lineno + 1
                    if n > MAX_FUNCTION_LINES:
                        long.append(f"{folder}/{path.name}:{node.lineno} {node.name} ({n} lines)")
    assert not long, long


def test_no_module_imports_another_modules_private_names():
    private = [f"{MODULES_BY_PATH[p]} imports {name} from {module}"
               for p in MODULES.values() for module, names, _ in _imports(p) for name in names
               if name.startswith("_") and module != MODULES_BY_PATH[p]]
    assert not private, private


MODULES_BY_PATH = {path: name for name, path in MODULES.items()}


def import_cycles(graph: dict[str, list[str]]) -> list[list[str]]:
    """Cycles of a directed graph (module -> modules it imports), one per back edge."""
    cycles, state = [], {}

    def visit(node, stack):
        state[node] = "open"
        for nxt in graph[node]:
            if state.get(nxt) == "open":
                cycles.append(stack[stack.index(nxt):] + [nxt])
            elif nxt not in state:
                visit(nxt, stack + [nxt])
        state[node] = "done"

    for name in graph:
        if name not in state:
            visit(name, [name])
    return cycles


def test_no_import_cycles_between_the_packages_modules():
    """Every import counts, those inside functions too: a cycle ties two modules together."""
    graph = {name: sorted({m for m, _, _ in _imports(path) if m in MODULES and m != name})
             for name, path in MODULES.items()}
    cycles = import_cycles(graph)
    assert not cycles, cycles


def test_the_cycle_check_finds_cycles():
    assert import_cycles({"a": ["b"], "b": ["c"], "c": ["a"]}) == [["a", "b", "c", "a"]]
    assert import_cycles({"a": ["b", "c"], "b": ["c"], "c": []}) == []


def test_the_checks_see_the_package():
    assert len(MODULES) > 40 and "vsloco.sim.runner" in MODULES
    assert "vsloco.studies.experiments.paper_study" in MODULES
    runner_imports = {m for m, _, _ in _imports(MODULES["vsloco.sim.runner"])}
    assert "vsloco.controller.walk" in runner_imports


def test_log_analysis_does_without_matplotlib():
    import subprocess
    import sys
    code = ("import sys; import vsloco.studies.log_analysis; "
            "print(any(m.split('.')[0] == 'matplotlib' for m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == "False"


def test_no_issue_numbers_in_the_packages_code():
    import re
    pattern = re.compile(r"\bissues? ?#?\d", re.IGNORECASE)
    found = [f"{path.relative_to(ROOT)}:{k}" for path in MODULES.values()
             for k, line in enumerate(path.read_text().splitlines(), 1) if pattern.search(line)]
    assert not found, found
