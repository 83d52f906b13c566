"""The shape of the code: a core without import cycles, small modules, a simulator node that
is only the plant, and a repository that refers to nothing outside itself."""
import ast
import subprocess

from conftest import ROOT

CORE = ROOT / "ros_ws" / "src" / "biped_core" / "biped_core"
MAX_LINES = 350


def core_imports() -> dict[str, set[str]]:
    """module -> the biped_core modules it imports (at any depth of the file)."""
    graph = {}
    for path in CORE.glob("*.py"):
        name = path.stem
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.level == 1:
                    deps |= {node.module} if node.module else {a.name for a in node.names}
                elif node.module and node.module.startswith("biped_core."):
                    deps.add(node.module.split(".")[1])
            elif isinstance(node, ast.Import):
                deps |= {a.name.split(".")[1] for a in node.names
                         if a.name.startswith("biped_core.")}
        graph[name] = {d.split(".")[0] for d in deps} - {name}
    return graph


def test_no_import_cycle_among_core_modules():
    graph = core_imports()
    assert {"constraints", "plant", "hybrid", "transition", "gait_design"} <= set(graph)
    state: dict[str, int] = {}

    def visit(n, trail):
        state[n] = 1
        for d in sorted(graph.get(n, ())):
            assert state.get(d) != 1, f"import cycle: {' -> '.join(trail + [n, d])}"
            if d not in state:
                visit(d, trail + [n])
        state[n] = 2
    for n in sorted(graph):
        if n not in state:
            visit(n, [])


def test_core_modules_are_small():
    sizes = {p.name: len(p.read_text().splitlines()) for p in CORE.glob("*.py")}
    big = {n: s for n, s in sizes.items() if s > MAX_LINES and n != "cli.py"}
    assert big == {}


def test_the_simulator_node_is_only_the_plant():
    text = (ROOT / "biped_sim_node" / "biped_sim_node" / "node.py").read_text()
    imported = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module)
    forbidden = {f"biped_core.{m}" for m in ("supervisor", "scheduler", "dlqr", "gains",
                                            "transition", "gait_design", "library_build",
                                            "control", "experiments")}
    assert imported & forbidden == set()
    assert "StepCommand" not in text and "STEP_COMMAND" not in text


def test_nothing_refers_outside_the_repository():
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    hits = []
    for f in files:
        path = ROOT / f
        if f == "tests/test_structure.py" or path.suffix in (".png", ".gif", ".mcap"):
            continue
        try:
            text = path.read_text()
        except (UnicodeDecodeError, OSError):
            continue
        for needle in ("MODEL.md", "DESIGN.md", "../shared", "/work/"):
            if needle in text:
                hits.append((f, needle))
    assert hits == []
