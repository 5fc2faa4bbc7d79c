"""Every Sphinx cross-reference in the package's docstrings (``:func:`.cycle.parcellate_cycle``` and the like)
names something that exists: modules moved into sub-packages left references to their old names behind."""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = re.compile(r":(mod|func|class|data|meth|attr|exc):`~?([\w.]+)`")


def _names_of(tree: ast.Module) -> dict[str, set[str]]:
    """Top-level names of a module (with what it imports, lazily too), and the members of each of its
    classes (key ``Class``)."""
    names: dict[str, set[str]] = {"": set()}
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            names[""].add(node.name)
            if isinstance(node, ast.ClassDef):  # methods, fields and the attributes its methods set on self
                fields = {n.target.id for n in node.body
                          if isinstance(n, ast.AnnAssign) and isinstance(n.target, ast.Name)}
                names[node.name] = {n.name for n in node.body if isinstance(n, ast.FunctionDef)} | fields | {
                    n.attr for n in ast.walk(node) if isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name)
                    and n.value.id == "self" and isinstance(n.ctx, ast.Store)}
        elif isinstance(node, (ast.Assign, ast.AnnAssign)):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            names[""] |= {t.id for t in targets if isinstance(t, ast.Name)}
    names[""] |= {a.asname or a.name for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) for a in node.names}
    return names


def _modules() -> dict[str, tuple[dict, str]]:
    """Dotted module name (without the package) → (its names, its source)."""
    found = {}
    for path in [*(ROOT / "core").rglob("*.py"), *(ROOT / "rv_addon").rglob("*.py")]:
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        source = path.read_text()
        found[".".join(parts)] = (_names_of(ast.parse(source)), source)
    return found


def _resolves(target: str, here: str, modules: dict) -> bool:
    target = target.lstrip(".").removeprefix("rv_parcellation.").removeprefix("rv_parcellation")
    parts = [p for p in target.split(".") if p]
    if not parts:
        return True
    if len(parts) == 1 and any(parts[0] in members for members in modules[here][0].values()):
        return True  # a name of this module, or a member of one of its classes (Sphinx looks there first)
    for cut in range(len(parts), -1, -1):  # the longest module prefix that exists, then attributes
        module_part, rest = ".".join(parts[:cut]), parts[cut:]
        candidates = [here] if not module_part else [m for m in modules
                                                     if m == module_part or m.endswith("." + module_part)]
        for name in candidates:
            names = modules[name][0]
            if not rest or (len(rest) == 1 and rest[0] in names[""]) or (
                    len(rest) == 2 and rest[0] in names and rest[1] in names[rest[0]]):
                return True
    return False


def test_every_cross_reference_resolves():
    modules = _modules()
    stale = [f"{name}: {role} {target}" for name, (_, source) in modules.items()
             for role, target in REFERENCE.findall(source) if not _resolves(target, name, modules)]
    assert stale == []


def test_the_checker_finds_a_moved_module():
    modules = _modules()
    assert _resolves("cycle.parcellate_cycle", "core.jobs.cycle_job", modules)
    assert _resolves("VolumeMesh.boundary_nodes", "core.parcellation.tetrahedralise", modules)
    assert not _resolves("remodelling_presets.available_cases", "core.sidebar.remodel_regions", modules)
    assert not _resolves("core.repair.repair_surface", "core.mesh.repair", modules)
