"""The house plan and the code agree: every import between rooms is an arrow of
docs/architecture.md's "Allowed imports" table, the arrows form no cycle, and no modules
import each other round a loop (an AST walk; nothing is imported)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PACKAGE = REPO / "exporter"
PLAN = REPO / "docs" / "architecture.md"


def plan() -> tuple[set[str], dict[str, set[str]]]:
    """(shared modules, room -> rooms it may import) as the plan states them."""
    text = PLAN.read_text()
    shared_par = text[text.index("Shared modules") : text.index("## Allowed imports")]
    shared = {s for s in re.findall(r"`([a-z_]+)`", shared_par) if not s.startswith("_")}
    table = text[text.index("| room | may import |") :].splitlines()[2:]
    allowed = {}
    for row in table:
        if not row.startswith("|"):
            break
        room, targets = (c.strip() for c in row.strip("|").split("|"))
        allowed[room] = {t.strip() for t in targets.split(",") if t.strip()}
    return shared, allowed


def modules() -> dict[str, Path]:
    """Dotted module name -> file, for every module of the package."""
    out = {}
    for f in sorted(PACKAGE.rglob("*.py")):
        parts = f.relative_to(REPO).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = f
    return out


def imports(path: Path, known: dict[str, Path], runtime_only: bool) -> set[str]:
    """The package modules `path` imports (``from pkg import sub`` counts as `pkg.sub`);
    with `runtime_only`, imports under ``if TYPE_CHECKING:`` are left out."""
    found: set[str] = set()

    def visit(node: ast.AST) -> None:
        for n in ast.iter_child_nodes(node):
            if runtime_only and isinstance(n, ast.If) and "TYPE_CHECKING" in ast.unparse(n.test):
                continue
            if isinstance(n, ast.Import):
                found.update(a.name for a in n.names)
            elif isinstance(n, ast.ImportFrom) and n.module and n.level == 0:
                subs = [f"{n.module}.{a.name}" for a in n.names]
                subs = [s for s in subs if s in known]
                found.update(subs)
                if len(subs) < len(n.names):
                    found.add(n.module)
            visit(n)

    visit(ast.parse(path.read_text()))
    out = set()
    for name in found:
        while name and name not in known:  # `exporter.surface.build.X` -> its module
            name = name.rpartition(".")[0]
        if name:
            out.add(name)
    return out


def room(module: str) -> str:
    """`exporter.surface.build` -> "surface"; `exporter.errors` -> "errors"."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "exporter"


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one node (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    found = []
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph.get(w, ())))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1:
                    found.append(sorted(comp))
    return found


def test_the_plan_names_every_room_once():
    shared, allowed = plan()
    rooms = {room(m) for m in modules()}
    assert rooms == shared | set(allowed), rooms ^ (shared | set(allowed))
    assert not shared & set(allowed)
    for targets in allowed.values():
        assert targets <= set(allowed), targets - set(allowed)


def test_allowed_arrows_form_no_cycle():
    _, allowed = plan()
    assert cycles(allowed) == []


def test_imports_between_rooms_follow_the_plan():
    shared, allowed = plan()
    known = modules()
    wrong = []
    for name, path in known.items():
        a = room(name)
        for target in imports(path, known, runtime_only=False):
            b = room(target)
            ok = a == b or b in shared if a in shared else a == b or b in shared | allowed[a]
            if not ok:
                wrong.append(f"{name} -> {target}")
    assert not wrong, "imports the plan does not allow:\n" + "\n".join(sorted(wrong))


def test_no_module_import_cycles():
    known = modules()
    graph = {m: imports(p, known, runtime_only=True) - {m} for m, p in known.items()}
    assert cycles(graph) == []


def test_cycle_finder_finds_a_loop():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
