"""The guard rails of the house, read from the source (the AST of every module in essize/,
nothing imported): no import cycles, no module reaching into another's private names,
config depending on no physics, no module-level state that changes, no file over 800 lines,
no private name in a package's ``__all__``. Each failure names the module, the line and
the name."""

from __future__ import annotations

import ast
import functools
import itertools
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "essize"
MAX_LINES = 800
PHYSICS = ("essize.effort", "essize.dynamics", "essize.regen", "essize.driving",
           "essize.network", "essize.timetable", "essize.profiles", "essize.sizing")
CONTAINERS = {"dict", "list", "set", "OrderedDict", "defaultdict"}
MUTATORS = {"append", "clear", "pop", "popitem", "update", "setdefault", "move_to_end",
            "add", "discard", "remove", "extend", "insert"}


# --------------------------------------------------------------------------------------
# the modules and their imports


@functools.cache
def modules() -> dict[str, Path]:
    """Every module of essize by its dotted name (a package by its ``__init__``)."""
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def is_package(name: str) -> bool:
    return modules()[name].name == "__init__.py"


def where(name: str, line: int) -> str:
    return f"{modules()[name].relative_to(ROOT)}:{line}"


@functools.cache
def tree(name: str) -> ast.Module:
    path = modules()[name]
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def is_type_checking(node: ast.If) -> bool:
    """``if TYPE_CHECKING:`` or ``if typing.TYPE_CHECKING:``."""
    test = node.test
    return ((isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
            or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"))


def walk(node: ast.AST, *, run_only: bool) -> Iterator[ast.AST]:
    """Every node under ``node``, depth first in source order; with ``run_only``, without
    the body of ``if TYPE_CHECKING:`` blocks (imports for annotations, never run)."""
    yield node
    for child in ast.iter_child_nodes(node):
        if run_only and isinstance(child, ast.If) and is_type_checking(child):
            for other in child.orelse:
                yield from walk(other, run_only=run_only)
        else:
            yield from walk(child, run_only=run_only)


def known(dotted: str) -> str | None:
    """The longest prefix of ``dotted`` that is a module of essize."""
    parts = dotted.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in modules():
            return ".".join(parts[:k])
    return None


def base_of(name: str, node: ast.ImportFrom) -> str:
    """The module ``from X import ...`` names, relative imports resolved."""
    if not node.level:
        return node.module or ""
    package = name.split(".") if is_package(name) else name.split(".")[:-1]
    anchor = package[:len(package) - (node.level - 1)]
    return ".".join(anchor + ([node.module] if node.module else []))


def imported(name: str, *, run_only: bool = True) -> Iterator[tuple[int, str]]:
    """``(line, module)`` for each module of essize that module ``name`` imports:
    ``import essize.a.b`` gives essize.a.b; ``from essize.pkg import x`` gives essize.pkg.x
    when x is a submodule, essize.pkg (its ``__init__``) otherwise, or the submodule a
    lazy essize.pkg imports x from (:func:`lazy_homes`)."""
    for node in walk(tree(name), run_only=run_only):
        if isinstance(node, ast.Import):
            for alias in node.names:
                target = known(alias.name)
                if target is not None:
                    yield node.lineno, target
        elif isinstance(node, ast.ImportFrom):
            base = known(base_of(name, node))
            if base is None:
                continue
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                yield node.lineno, sub if sub in modules() else lazy_home(base, alias.name)


@functools.cache
def lazy_homes(package: str) -> dict[str, str]:
    """A package whose ``__init__`` hands on its names lazily (a module-level
    ``__getattr__``, PEP 562) imports a name's submodule when the name is first taken
    from it; the submodule is the one its ``if TYPE_CHECKING:`` block imports the name
    from. ``{name: submodule}``, empty for a package that is not lazy."""
    body = tree(package).body
    if not any(isinstance(n, ast.FunctionDef) and n.name == "__getattr__" for n in body):
        return {}
    homes = {}
    for node in body:
        if isinstance(node, ast.If) and is_type_checking(node):
            for inner in node.body:
                if isinstance(inner, ast.ImportFrom):
                    home = known(base_of(package, inner))
                    for alias in inner.names:
                        if home is not None:
                            homes[alias.asname or alias.name] = home
    return homes


def lazy_home(module: str, name: str) -> str:
    """The module ``from module import name`` runs: the name's submodule in a lazy
    package, ``module`` itself otherwise."""
    return lazy_homes(module).get(name, module) if is_package(module) else module


def bindings(name: str) -> dict[str, str]:
    """The names module ``name``'s imports bind to modules of essize (anywhere in it):
    ``import essize.a as m`` binds m, ``import essize.a`` binds essize, ``from essize import
    a`` binds a (a submodule; a name taken from a module binds no module)."""
    bound = {}
    for node in walk(tree(name), run_only=False):
        if isinstance(node, ast.Import):
            for alias in node.names:
                top = alias.asname or alias.name.split(".")[0]
                target = known(alias.name if alias.asname else top)
                if target is not None:
                    bound[top] = target
        elif isinstance(node, ast.ImportFrom):
            base = known(base_of(name, node))
            for alias in node.names:
                if base is not None and f"{base}.{alias.name}" in modules():
                    bound[alias.asname or alias.name] = f"{base}.{alias.name}"
    return bound


def ancestors(name: str) -> list[str]:
    parts = name.split(".")
    return [".".join(parts[:k]) for k in range(1, len(parts))]


@functools.cache
def graph() -> dict[str, dict[str, int]]:
    """Import edges ``{module: {imported module: first line}}``, run-time imports only.
    Importing essize.a.b runs essize.a's ``__init__`` first: an edge to each parent
    package too, but for the importer's own (already running when the importer runs);
    ``from essize.a import name`` from inside essize.a is an edge to its ``__init__``."""
    edges: dict[str, dict[str, int]] = {name: {} for name in modules()}
    for name in modules():
        own = set(ancestors(name))
        for line, target in imported(name):
            parents = [p for p in ancestors(target) if p not in own]
            for dst in [*parents, target]:
                if dst != name:
                    edges[name].setdefault(dst, line)
    return edges


def shortest_path(start: str, goal: Callable[[str], bool]) -> list[str] | None:
    """The shortest import path from ``start`` to a module ``goal`` holds for (both ends
    included; a path back to ``start`` is a cycle)."""
    before: dict[str, str] = {}
    queue = deque([start])
    while queue:
        node = queue.popleft()
        for dst in graph()[node]:
            if goal(dst):
                path = [dst, node]
                while path[-1] != start:
                    path.append(before[path[-1]])
                return path[::-1]
            if dst not in before and dst != start:
                before[dst] = node
                queue.append(dst)
    return None


def shown(path: list[str]) -> str:
    """``a -> b -> a`` with the line of each import."""
    steps = [f"{a} ({where(a, graph()[a][b])})" for a, b in itertools.pairwise(path)]
    return " -> ".join([*steps, path[-1]])


# --------------------------------------------------------------------------------------
# 1. no import cycles


def cycles() -> list[list[str]]:
    """The shortest cycle through each module that is on one, each cycle once."""
    found: dict[frozenset[tuple[str, str]], list[str]] = {}
    for name in sorted(modules()):
        path = shortest_path(name, name.__eq__)
        if path is not None:
            found.setdefault(frozenset(itertools.pairwise(path)), path)
    return sorted(found.values(), key=lambda p: (len(p), p))


def test_no_import_cycles() -> None:
    """Walks every Import and ImportFrom (inside functions too) of essize's modules;
    imports under ``if TYPE_CHECKING:`` are left out: they serve annotations only and are
    never run. Importing essize.a.b runs essize.a's ``__init__`` too, and a package's
    ``__init__`` imports what it imports."""
    found = cycles()
    assert not found, f"{len(found)} import cycles:\n" + "\n".join(shown(c) for c in found)


# --------------------------------------------------------------------------------------
# 2. no module reaches into another's private names


def private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_module_owner(dotted: str) -> str | None:
    """The package that a private module on ``dotted`` (essize.a._b.c: essize.a) belongs
    to, or None when no part of it is private."""
    parts = dotted.split(".")
    for k, part in enumerate(parts):
        if private(part):
            return ".".join(parts[:k])
    return None


def private_uses(name: str) -> Iterator[str]:
    for line, target in imported(name, run_only=False):
        owner = private_module_owner(target)
        if owner is not None and not name.startswith(owner + "."):
            yield f"{where(name, line)}: {name} imports {target}, private to {owner}"
    bound = bindings(name)
    for node in walk(tree(name), run_only=False):
        if isinstance(node, ast.ImportFrom):
            base = known(base_of(name, node))
            for alias in node.names:
                if (base is not None and private(alias.name)
                        and f"{base}.{alias.name}" not in modules()):
                    yield f"{where(name, node.lineno)}: {name} imports {alias.name} from {base}"
        elif isinstance(node, ast.Attribute) and private(node.attr):
            owner = dotted_module(node.value, bound)
            if owner is None or owner == name:
                continue
            if f"{owner}.{node.attr}" in modules() and name.startswith(owner + "."):
                continue                          # a private module of its own package
            yield f"{where(name, node.lineno)}: {name} uses {owner}.{node.attr}"


def dotted_module(node: ast.expr, bound: dict[str, str]) -> str | None:
    """The module of essize that ``mod`` or ``essize.a.b`` names, through the import
    bindings ``bound``."""
    if isinstance(node, ast.Name):
        return bound.get(node.id)
    if isinstance(node, ast.Attribute):
        outer = dotted_module(node.value, bound)
        if outer is not None and f"{outer}.{node.attr}" in modules():
            return f"{outer}.{node.attr}"
    return None


def test_no_module_imports_a_private_name_of_another() -> None:
    """No ``from essize.x import _y`` (one leading underscore; dunders such as __version__
    are public) and no ``mod._y`` on a module bound by ``import essize.x as mod`` or
    ``from essize import x``. A private module (essize.pkg._m) is its package's: its
    package's modules may import it, no other may (annotation-only imports count too)."""
    found = [use for name in sorted(modules()) for use in private_uses(name)]
    assert not found, f"{len(found)} private names used across modules:\n" + "\n".join(found)


# --------------------------------------------------------------------------------------
# 3. config depends on no physics


def is_physics(name: str) -> bool:
    return any(name == p or name.startswith(p + ".") for p in PHYSICS)


def test_config_depends_on_no_physics() -> None:
    """No module of essize.config imports, directly or through others (the graph of
    test_no_import_cycles), a module of the physics: effort, dynamics, regen, driving,
    network, timetable, profiles, sizing (and their submodules). Each config module that
    does is shown with its shortest path to the physics."""
    found = []
    for name in sorted(m for m in modules() if m == "essize.config"
                       or m.startswith("essize.config.")):
        path = shortest_path(name, is_physics)
        if path is not None:
            found.append(shown(path))
    assert not found, f"{len(found)} paths from config to the physics:\n" + "\n".join(found)


# --------------------------------------------------------------------------------------
# 4. no module-level state that changes


def module_level(body: list[ast.stmt]) -> Iterator[ast.stmt]:
    """The statements run at import, in blocks (if, try, with) but not in functions or
    classes."""
    for node in body:
        yield node
        if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            for field in ("body", "orelse", "finalbody"):
                yield from module_level(getattr(node, field, []))
            for handler in getattr(node, "handlers", []):
                yield from module_level(handler.body)


def is_container(value: ast.expr | None) -> bool:
    """A dict, list or set literal (or comprehension), or a call of dict, list, set,
    OrderedDict or defaultdict (bare or as ``collections.X``)."""
    if isinstance(value, (ast.Dict, ast.List, ast.Set, ast.DictComp, ast.ListComp,
                          ast.SetComp)):
        return True
    if isinstance(value, ast.Call):
        func = value.func
        called = func.id if isinstance(func, ast.Name) else getattr(func, "attr", None)
        return called in CONTAINERS
    return False


def containers(name: str) -> dict[str, int]:
    """Names bound at module level to a mutable container: ``{name: line}``."""
    bound = {}
    for node in module_level(tree(name).body):
        if isinstance(node, ast.Assign) and is_container(node.value):
            targets = [t for t in node.targets if isinstance(t, ast.Name)]
        elif isinstance(node, ast.AnnAssign) and is_container(node.value):
            targets = [node.target] if isinstance(node.target, ast.Name) else []
        else:
            continue
        for target in targets:
            bound.setdefault(target.id, node.lineno)
    return bound


def root_name(node: ast.expr) -> str | None:
    """``NAME`` of ``NAME[a][b]``."""
    while isinstance(node, ast.Subscript):
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def mutations(name: str) -> Iterator[tuple[int, str, str]]:
    """``(line, NAME, how)`` for each change of a module-level name anywhere in module
    ``name``."""
    for node in walk(tree(name), run_only=False):
        if isinstance(node, (ast.Assign, ast.AugAssign, ast.AnnAssign, ast.Delete)):
            targets = node.targets if isinstance(node, (ast.Assign, ast.Delete)) else [
                node.target]
            for target in targets:
                if isinstance(target, ast.Subscript) and root_name(target):
                    verb = "del" if isinstance(node, ast.Delete) else "item assignment"
                    yield node.lineno, str(root_name(target)), verb
                elif isinstance(node, ast.AugAssign) and isinstance(target, ast.Name):
                    yield node.lineno, target.id, "augmented assignment"
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
              and node.func.attr in MUTATORS and isinstance(node.func.value, ast.Name)):
            yield node.lineno, node.func.value.id, f".{node.func.attr}()"
        elif isinstance(node, ast.Global):
            for rebound in node.names:
                yield node.lineno, rebound, "global"


def test_no_module_level_mutable_caches() -> None:
    """No module binds at module level a dict, list, set, OrderedDict or defaultdict that
    is then changed anywhere in it (item assignment or deletion, augmented assignment,
    .append/.clear/.pop/.popitem/.update/.setdefault/.move_to_end/.add/.discard/.remove/
    .extend/.insert), and no function rebinds a module-level name through ``global``
    (state, whatever the name first held). Constants never changed are allowed. (The
    names are matched within the module, not through aliases or from other modules.)"""
    found = []
    for name in sorted(modules()):
        bound = containers(name)
        for line, target, how in mutations(name):
            if how == "global" or target in bound:
                first = f", bound at line {bound[target]}" if target in bound else ""
                found.append(f"{where(name, line)}: {name}.{target} changed by {how}{first}")
    assert not found, f"{len(found)} changes of module-level state:\n" + "\n".join(found)


# --------------------------------------------------------------------------------------
# 5. no oversized modules


def test_no_oversized_modules() -> None:
    sizes = {name: len(path.read_text(encoding="utf-8").splitlines())
             for name, path in modules().items()}
    found = [f"{modules()[name].relative_to(ROOT)}: {n} lines ({name})"
             for name, n in sorted(sizes.items(), key=lambda kv: -kv[1]) if n > MAX_LINES]
    assert not found, f"{len(found)} modules over {MAX_LINES} lines:\n" + "\n".join(found)


# --------------------------------------------------------------------------------------
# 6. no private name in __all__


def exported(name: str) -> Iterator[tuple[int, str]]:
    """``(line, name)`` for each text in an ``__all__`` assigned or extended at module
    level."""
    for node in module_level(tree(name).body):
        if isinstance(node, ast.Assign):
            targets = node.targets
        elif isinstance(node, (ast.AnnAssign, ast.AugAssign)):
            targets = [node.target]
        else:
            continue
        if any(isinstance(t, ast.Name) and t.id == "__all__" for t in targets) and (
                node.value is not None):
            for item in ast.walk(node.value):
                if isinstance(item, ast.Constant) and isinstance(item.value, str):
                    yield item.lineno, item.value


def test_public_packages_export_no_private_names() -> None:
    found = [f"{where(name, line)}: {name}.__all__ lists {entry}"
             for name in sorted(modules()) for line, entry in exported(name)
             if entry.startswith("_")]
    assert not found, f"{len(found)} private names in __all__:\n" + "\n".join(found)
