"""The shape of the code: no import that runs back, small modules, a simulator node that is
only the plant, a checked equation index and module table, and a repository that refers to
nothing outside itself."""
import ast
import importlib
import re
import subprocess

import pytest

from conftest import ROOT

CORE = ROOT / "ros_ws" / "src" / "biped_core" / "biped_core"
MAX_LINES = 350
# Every package of the project, by its top-level folder.
PACKAGES = {"biped_core": CORE, "biped_bringup": ROOT / "ros_ws" / "src" / "biped_bringup" /
            "biped_bringup", "biped_sim_node": ROOT / "biped_sim_node" / "biped_sim_node",
            "controller_node": ROOT / "controller_node" / "controller_node",
            "gait_manager_node": ROOT / "gait_manager_node" / "gait_manager_node"}


def project_modules() -> dict[str, "Path"]:  # noqa: F821
    """Dotted module name -> file, for every module of the project's packages."""
    out = {}
    for pkg, folder in PACKAGES.items():
        for path in folder.rglob("*.py"):
            rel = path.relative_to(folder).with_suffix("")
            parts = [pkg, *rel.parts]
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def project_imports() -> dict[str, set[str]]:
    """module -> the project modules it imports (at any depth of the file)."""
    mods = project_modules()
    graph = {}
    for name, path in mods.items():
        pkg = name if path.name == "__init__.py" else name.rpartition(".")[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")[:len(pkg.split(".")) - node.level + 1]
                    base = ".".join(up + ([base] if base else []))
                cands = [base] + [f"{base}.{a.name}" for a in node.names]
                deps |= {c for c in cands if c in mods}
            elif isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name in mods}
        graph[name] = deps - {name}
    return graph


def assert_acyclic(graph: dict[str, set[str]]) -> None:
    """No import cycle in ``graph`` (module -> the modules it imports): depth first."""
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


def test_no_module_imports_a_module_that_imports_it_back():
    graph = project_imports()
    assert {"biped_core.plant", "biped_core.hybrid", "biped_bringup.tools.cli",
            "biped_bringup.log.replay", "biped_sim_node.node"} <= set(graph)
    assert_acyclic(graph)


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
    assert_acyclic(graph)


def test_every_module_is_small():
    """No module of the project over MAX_LINES, the two command-line files included."""
    sizes = {n: len(p.read_text().splitlines()) for n, p in project_modules().items()}
    assert {n: s for n, s in sizes.items() if s > MAX_LINES} == {}
    assert sizes["biped_core.cli"] <= MAX_LINES and sizes["biped_bringup.tools.cli"] <= MAX_LINES


def test_the_simulator_node_is_only_the_plant():
    text = (ROOT / "biped_sim_node" / "biped_sim_node" / "node.py").read_text()
    imported = set()
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.ImportFrom) and node.module:
            imported.add(node.module)
    forbidden = {f"biped_core.{m}" for m in ("supervisor", "scheduler", "dlqr", "engine_gains",
                                            "transition", "gait_design", "library_build",
                                            "control", "experiments", "walking")}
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


def _equation_rows():
    """(paper item, [(module, dotted name)]) of every row of docs/equations.md."""
    rows = []
    for line in (ROOT / "docs" / "equations.md").read_text().splitlines():
        cells = [c.strip() for c in line.split("|")[1:-1]]
        if len(cells) != 3 or cells[0] in ("paper", "---") or set(cells[0]) <= {"-"}:
            continue
        refs, module = [], None
        for token in re.findall(r"`([^`]+)`", cells[2]):
            if token.endswith(".py"):
                module = token[:-3]
            elif "/" in token or "." in token and token.endswith((".yaml", ".md")):
                module = None                            # a data file: its keys are no code
            elif module is not None and re.fullmatch(r"[A-Za-z_][\w.]*", token):
                refs.append((module, token))
        rows.append((cells[0], refs))
    return rows


def _numbers(doc: str) -> set[int]:
    """The equation numbers a docstring names: "eq. (11)", "eqs. (3)-(7)", "eqs. 25-26"."""
    out = set()
    for m in re.finditer(r"eqs?\.\s*((?:\(?\d+\)?(?:\s*(?:-|,|and)\s*)?)+)", doc, re.I):
        text = m.group(1)
        for a, b in re.findall(r"(\d+)\)?\s*-\s*\(?(\d+)", text):
            out |= set(range(int(a), int(b) + 1))
        out |= {int(n) for n in re.findall(r"\d+", text)}
    return out


def test_the_equation_index_names_functions_that_exist_and_name_their_equation():
    rows = _equation_rows()
    assert len(rows) >= 30
    missing, silent, elsewhere = [], [], []
    for item, refs in rows:
        assert refs, f"{item}: no function named"
        for mod, dotted in refs:
            obj = module = importlib.import_module(f"biped_core.{mod}")
            try:
                for part in dotted.split("."):
                    obj = getattr(obj, part)
            except AttributeError:
                missing.append(f"{mod}.{dotted}")
                continue
            top = getattr(module, dotted.split(".")[0])        # a function or class
            if callable(top) and top.__module__ != module.__name__:
                elsewhere.append(f"{mod}.{dotted} (defined in {top.__module__})")
            # A constant (a matrix) is documented by its module.
            doc = (obj.__doc__ if callable(obj) else module.__doc__) or ""
            eq = re.match(r"eq\. \((\d+)\)", item)
            if eq:
                ok = int(eq.group(1)) in _numbers(doc)
            else:
                key = re.search(r"(Algorithm \d|Table \d|section [\d.]+|physical constraints)",
                               item).group(1)
                ok = key.lower() in doc.lower() or (key == "physical constraints" and
                                                    "constraint" in doc.lower())
            if not ok:
                silent.append(f"{item}: {mod}.{dotted}")
    assert missing == [], missing
    assert elsewhere == [], elsewhere           # a newcomer opens the file the row names
    assert silent == [], silent


def test_the_architecture_lists_every_module():
    """docs/architecture.md names every module (a node's ``node`` module by its package)."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    mods = project_modules()
    absent = []
    for name, path in mods.items():
        if path.name == "__init__.py":
            continue                                    # a package: its modules are listed
        short = name.rsplit(".", 1)[-1]
        owner = name.split(".")[0]
        if f"`{short}`" not in text and f"`{name}`" not in text and not (
                short == "node" and f"`{owner}`" in text):
            absent.append(name)
    assert absent == []


def test_tests_name_statuses_not_numbers():
    hits = [f"{p.name}: {line.strip()}" for p in (ROOT / "tests").glob("*.py")
            for line in p.read_text().splitlines()
            if re.search(r"status == [0-9]", line) and p.name != "test_structure.py"]
    assert hits == []


def test_the_core_names_the_simulators_statuses_as_the_message_does():
    from biped_core.modes import RunStatus
    text = (ROOT / "ros_ws" / "src" / "biped_interfaces" / "msg" / "SimStatus.msg").read_text()
    consts = dict(re.findall(r"^uint8 ([A-Z_]+) = (\d+)", text, re.M))
    assert {k: int(v) for k, v in consts.items()} == {s.name: s.value for s in RunStatus}


@pytest.mark.parametrize("node,module", [("biped_sim_node", "biped_sim_node.parameters"),
                                         ("controller_node", "controller_node.node"),
                                         ("gait_manager_node", "gait_manager_node.node")])
def test_each_nodes_config_lists_its_parameters_with_their_defaults(node, module):
    """A node's config/<node>.yaml holds exactly the parameters it declares, each at the
    default of its table."""
    import importlib

    import yaml
    table = importlib.import_module(module).PARAMETERS
    doc = yaml.safe_load((ROOT / node / "config" / f"{node}.yaml").read_text())
    values = doc[node]["ros__parameters"]
    assert list(values) == [name for name, _, _ in table]
    for name, default, _ in table:
        assert values[name] == default, name
