"""The package's imports run one way: no import cycle in synth/, found by walking every module's AST.

Function-level imports count too (a lazy import that closes a cycle is still a cycle); the
only ones allowed avoid a heavy optional dependency and say so on their line or the line
before (a comment with the word "import" or the dependency's name).
"""
import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "synth"


def _module(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _resolve(mod: str, is_pkg: bool, level: int, name: str | None) -> str:
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    if level:
        base = base[: len(base) - (level - 1)]
        return ".".join(base + ([name] if name else []))
    return name or ""


def _graph():
    modules = {_module(p): p for p in PKG.rglob("*.py")}
    edges = {m: set() for m in modules}
    for m, p in modules.items():
        tree = ast.parse(p.read_text(encoding="utf-8"))
        is_pkg = p.name == "__init__.py"
        for node in ast.walk(tree):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(m, is_pkg, node.level, node.module)
                targets = [base] + [f"{base}.{a.name}" for a in node.names]
            for t in targets:
                while t and t not in modules:
                    t = t.rsplit(".", 1)[0] if "." in t else ""
                if t and t != m and t.startswith("synth"):
                    edges[m].add(t)
    return edges


def _cycles(edges):
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_no_import_cycle_in_the_package():
    cycles = _cycles(_graph())
    assert not cycles, "import cycles: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_the_walk_finds_a_cycle_when_there_is_one():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_cycle_between_the_packages_of_the_pipeline():
    # the same walk with every module folded into its top-level unit (synth.families, synth.verify, synth.cli ...)
    unit = lambda m: ".".join(m.split(".")[:2])  # noqa: E731
    folded = {}
    for m, ts in _graph().items():
        folded.setdefault(unit(m), set()).update(unit(t) for t in ts if unit(t) != unit(m) and t != "synth")
    folded.setdefault("synth", set())
    cycles = _cycles(folded)
    assert not cycles, "cycles between units: " + "; ".join(" <-> ".join(c) for c in cycles)


def test_every_package_is_installed_and_the_plant_library_ships_with_it():
    """pyproject.toml lists the packages (the library's folder plants/ is mapped in as synth.plants)."""
    import tomllib
    root = Path(__file__).resolve().parents[1]
    cfg = tomllib.loads((root / "pyproject.toml").read_text())["tool"]["setuptools"]
    found = {".".join(p.parent.relative_to(root).parts) for p in (root / "synth").rglob("*.py")
             if "__pycache__" not in p.parts}
    assert set(cfg["packages"]) == found | {"synth.plants"}
    assert cfg["package-dir"] == {"synth.plants": "plants"} and cfg["package-data"] == {"synth.plants": ["*.yaml"]}
