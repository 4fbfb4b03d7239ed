"""The architecture holds: layers point down, no streamlit, no private names across packages
(imported or read as attributes).

docs/architecture.md explains the layers; pyproject.toml ``[tool.importlinter]`` declares them.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
LIB = ROOT / "causalnav"


def _module_name(path: Path, root: Path) -> tuple[str, bool]:
    rel = path.relative_to(root).with_suffix("")
    is_init = rel.name == "__init__"
    return ".".join(rel.parts[:-1] if is_init else rel.parts), is_init


def _resolve(importer: str, is_init: bool, level: int, module: str | None) -> str:
    if level == 0:
        return module or ""
    base = importer.split(".") if is_init else importer.split(".")[:-1]
    base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def _unit(module: str, lib: Path) -> str:
    """What counts as one package: causalnav.<sub> for a subpackage, else the module itself."""
    parts = module.split(".")
    if len(parts) >= 2 and (lib / parts[1]).is_dir():
        return ".".join(parts[:2])
    return module


def _private_imports_across_packages(root: Path = ROOT) -> list[str]:
    lib = root / "causalnav"
    found = []
    for path in sorted(lib.rglob("*.py")):
        importer, is_init = _module_name(path, root)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if not isinstance(node, ast.ImportFrom):
                continue
            target = _resolve(importer, is_init, node.level, node.module)
            if not target.startswith("causalnav.") or _unit(target, lib) == _unit(importer, lib):
                continue
            for alias in node.names:
                if alias.name.startswith("_") and not alias.name.startswith("__"):
                    found.append(
                        f"{path.relative_to(root)}:{node.lineno} imports {target}.{alias.name}"
                    )
    return found


def test_no_private_imports_across_packages():
    found = _private_imports_across_packages()
    assert not found, (
        "a private name is used outside its package; make it public (no "
        "underscore) in its module or move the user into the package:\n" + "\n".join(found)
    )


def test_private_import_check_catches_one(tmp_path):
    """The checker is not vacuous: across packages it reports, within a package it allows."""
    files = {
        "causalnav/__init__.py": "",
        "causalnav/model/__init__.py": "",
        "causalnav/model/features.py": "_X = 1\n",
        "causalnav/model/cbn.py": "from .features import _X\n",
        "causalnav/search/__init__.py": "",
        "causalnav/search/bfs.py": (
            "import math\n\n\ndef f():\n    from ..model.features import _X\n"
        ),
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text, encoding="utf-8")
    assert _private_imports_across_packages(tmp_path) == [
        "causalnav/search/bfs.py:5 imports causalnav.model.features._X"
    ]


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


class _PrivateDefinitions(ast.NodeVisitor):
    """The private names a module can hand out as attributes: its functions and classes
    (methods too), names bound at module or class level (imports, assignments, dataclass
    fields), every ``x._name = ...``, and ``setattr(x, "_name", ...)`` /
    ``object.__setattr__(x, "_name", ...)`` (frozen dataclasses). A function's local
    variables are no attributes and are left out."""

    def __init__(self) -> None:
        self.names: set[str] = set()
        self._in_function = 0

    def _add(self, name: str) -> None:
        if _is_private(name):
            self.names.add(name)

    def _function(self, node) -> None:
        if not isinstance(node, ast.Lambda):
            self._add(node.name)
        self._in_function += 1
        self.generic_visit(node)
        self._in_function -= 1

    visit_FunctionDef = visit_AsyncFunctionDef = visit_Lambda = _function

    def visit_ClassDef(self, node: ast.ClassDef) -> None:
        self._add(node.name)
        self.generic_visit(node)

    def visit_Name(self, node: ast.Name) -> None:
        if isinstance(node.ctx, ast.Store) and not self._in_function:
            self._add(node.id)

    def visit_alias(self, node: ast.alias) -> None:
        if not self._in_function:
            self._add((node.asname or node.name).split(".")[0])

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if isinstance(node.ctx, ast.Store):
            self._add(node.attr)
        self.generic_visit(node)

    def visit_Call(self, node: ast.Call) -> None:
        f = node.func
        sets = (
            isinstance(f, ast.Name)
            and f.id == "setattr"
            or isinstance(f, ast.Attribute)
            and f.attr == "__setattr__"
        )
        if (
            sets
            and len(node.args) >= 2
            and isinstance(node.args[1], ast.Constant)
            and isinstance(node.args[1].value, str)
        ):
            self._add(node.args[1].value)
        self.generic_visit(node)


def _private_attributes_across_packages(root: Path = ROOT) -> list[str]:
    """Every ``<expr>._name`` read in a package of causalnav when ``_name`` is defined
    (:class:`_PrivateDefinitions`) only in other packages (a package as in :func:`_unit`).

    Which object ``<expr>`` is cannot be known without running the code, so the rule goes by
    the name: a private name defined nowhere in the reading package but somewhere else in
    causalnav is that other package's. A name defined in both is not reported (it may be
    the reader's own); one causalnav never defines (a private name of the standard library
    or of a dependency) is not this rule's business. ``getattr(x, "_name")`` is not seen.
    """
    lib = root / "causalnav"
    modules = []
    owners: dict[str, set[str]] = {}
    for path in sorted(lib.rglob("*.py")):
        unit = _unit(_module_name(path, root)[0], lib)
        tree = ast.parse(path.read_text(encoding="utf-8"))
        modules.append((path, unit, tree))
        definitions = _PrivateDefinitions()
        definitions.visit(tree)
        for name in definitions.names:
            owners.setdefault(name, set()).add(unit)
    found = []
    for path, unit, tree in modules:
        reads = [
            node
            for node in ast.walk(tree)
            if isinstance(node, ast.Attribute)
            and not isinstance(node.ctx, ast.Store)
            and _is_private(node.attr)
            and unit not in owners.get(node.attr, {unit})
        ]
        reads.sort(key=lambda node: (node.lineno, node.col_offset))
        found += [
            f"{path.relative_to(root)}:{node.lineno} reads {ast.unparse(node)}, "
            f"private to {', '.join(sorted(owners[node.attr]))}"
            for node in reads
        ]
    return found


def test_no_private_attributes_across_packages():
    found = _private_attributes_across_packages()
    assert not found, (
        "a private attribute is read outside the package that defines it; "
        "give its owner a public name for it (a method, property or "
        "function):\n" + "\n".join(found)
    )


def test_private_attribute_check_catches_one(tmp_path):
    """Across packages it reports a read (of a method, a dataclass field, a module's name, an
    attribute set through object.__setattr__); within a package, a name the reading package
    defines too, and a dependency's private name, it allows."""
    files = {
        "causalnav/__init__.py": "",
        "causalnav/model/__init__.py": "",
        "causalnav/model/space.py": (
            "from dataclasses import dataclass\n\n\n_TABLE = {}\n\n\n@dataclass\n"
            "class Space:\n    _cache: dict\n\n    def __post_init__(self):\n"
            "        object.__setattr__(self, '_index', 1)\n        self._shared = 2\n\n"
            "    def _check(self):\n        return self._index\n"
        ),
        "causalnav/model/user.py": "def f(space):\n    return space._index, space._check()\n",
        "causalnav/search/__init__.py": "",
        "causalnav/search/bfs.py": (
            "import zipfile\n\nfrom ..model import space as sp\n\n\n"
            "def f(space):\n    space._shared = 3\n    return (space._index, space._check(),\n"
            "            space._cache, sp._TABLE, space._shared, zipfile._EndRecData)\n"
        ),
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text, encoding="utf-8")
    assert _private_attributes_across_packages(tmp_path) == [
        "causalnav/search/bfs.py:8 reads space._index, private to causalnav.model",
        "causalnav/search/bfs.py:8 reads space._check, private to causalnav.model",
        "causalnav/search/bfs.py:9 reads space._cache, private to causalnav.model",
        "causalnav/search/bfs.py:9 reads sp._TABLE, private to causalnav.model",
    ]


def _layers() -> list[list[str]]:
    config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
    contracts = config["tool"]["importlinter"]["contracts"]
    layers = next(c for c in contracts if c["type"] == "layers")["layers"]
    return [[m.strip() for m in layer.replace(":", "|").split("|")] for layer in layers]


def test_every_package_and_module_is_in_a_layer():
    """A new subpackage or ground-floor module outside the contract would escape it."""
    declared = {m for layer in _layers() for m in layer}
    present = {
        f"causalnav.{p.name}" for p in LIB.iterdir() if p.is_dir() and (p / "__init__.py").exists()
    }
    present |= {
        f"causalnav.{p.stem}" for p in LIB.glob("*.py") if p.stem not in ("__init__", "__main__")
    }
    assert present - declared == set(), (
        f"not in pyproject.toml's layers contract: {sorted(present - declared)}; add each to "
        "the layer it belongs to (docs/architecture.md 'The layers')."
    )


def test_import_linter_contracts_hold():
    exe = Path(sys.executable).with_name("lint-imports")
    if not exe.exists():
        pytest.fail(
            f"{exe} not found: install the dev requirements (pip install -r requirements-dev.txt)"
        )
    res = subprocess.run(
        [str(exe), "--no-cache"], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]
    assert "0 broken" in res.stdout


def test_architecture_doc_shows_the_current_graph():
    """docs/architecture.md's picture is the output of docs/scripts/layers.py, not a drawing."""
    res = subprocess.run(
        [sys.executable, str(ROOT / "docs" / "scripts" / "layers.py")],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert res.returncode == 0, res.stderr
    doc = (ROOT / "docs" / "architecture.md").read_text(encoding="utf-8")
    block = doc.split("<!-- layers.py -->\n", 1)[1].split("<!-- /layers.py -->", 1)[0]
    assert block.strip() == res.stdout.strip(), (
        "docs/architecture.md is out of date: paste the output of "
        "`python docs/scripts/layers.py` between its <!-- layers.py --> markers"
    )


def _module_graph(root: Path = ROOT):
    """causalnav's modules and who imports whom, function-level imports included (a
    package's ``__init__`` counts as the package)."""
    import networkx as nx

    lib = root / "causalnav"
    modules = {_module_name(p, root)[0] for p in lib.rglob("*.py")}
    graph = nx.DiGraph()
    for path in sorted(lib.rglob("*.py")):
        importer, is_init = _module_name(path, root)
        graph.add_node(importer)
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = _resolve(importer, is_init, node.level, node.module)
                targets = [
                    f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base
                    for a in node.names
                ]
            else:
                continue
            for t in targets:
                while t and t not in modules:  # causalnav.x.y.name -> causalnav.x.y
                    t = t.rpartition(".")[0]
                if t and t != importer and not (is_init and t.startswith(importer + ".")):
                    graph.add_edge(importer, t)
    return graph


def test_no_import_cycles_between_modules():
    """No two modules import each other, directly or around a loop (a package's
    ``__init__`` handing on its own submodules' names is not a loop)."""
    import networkx as nx

    graph = _module_graph()
    assert graph.number_of_edges() > 50  # the graph was read
    assert sorted(sorted(c) for c in nx.simple_cycles(graph)) == []


def test_cycle_check_catches_one(tmp_path):
    pkg = tmp_path / "causalnav"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from .b import x\n")
    (pkg / "b.py").write_text("def f():\n    from .a import y\n")
    import networkx as nx

    assert [sorted(c) for c in nx.simple_cycles(_module_graph(tmp_path))] == [
        ["causalnav.a", "causalnav.b"]
    ]
