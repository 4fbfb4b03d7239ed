"""Print the package graph of causalnav as a mermaid block (docs/architecture.md's picture).

    python docs/scripts/layers.py            # the block, as pasted in docs/architecture.md
    python docs/scripts/layers.py --full     # every ground-floor module as its own node

Nodes are the subpackages (``causalnav.data``, ...) and the top-level modules; an edge
``a --> b`` means some module of ``a`` imports one of ``b`` (at module level or inside a
function, as import-linter counts them). When ``pyproject.toml`` declares an import-linter
``layers`` contract, nodes are grouped into its layers, top to bottom. Offline, standard
library only; reads the source, imports nothing.
"""

from __future__ import annotations

import argparse
import ast
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
LIB = ROOT / "causalnav"
SKIP = {"causalnav", "causalnav.__main__"}  # the root re-exports everything; not a layer


def unit(module: str) -> str:
    """causalnav.<sub> for anything in a subpackage; a top-level module is its own unit."""
    return ".".join(module.split(".")[:2])


def is_module(name: str) -> bool:
    rel = Path(*name.split("."))
    return (ROOT / rel.with_suffix(".py")).exists() or (ROOT / rel / "__init__.py").exists()


def edges() -> set[tuple[str, str]]:
    out = set()
    for path in sorted(LIB.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        is_init = rel.name == "__init__"
        module = ".".join(rel.parts[:-1] if is_init else rel.parts)
        if module in SKIP:
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets = []
            if isinstance(node, ast.ImportFrom):
                base = module.split(".") if is_init else module.split(".")[:-1]
                if node.level:
                    base = base[: len(base) - (node.level - 1)]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                targets = [
                    f"{target}.{a.name}" if target == "causalnav" else target for a in node.names
                ]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            for target in targets:
                if (
                    target.startswith("causalnav.")
                    and target not in SKIP
                    and is_module(unit(target))
                    and unit(target) != unit(module)
                ):
                    out.add((unit(module), unit(target)))
    return out


def layers() -> list[list[str]]:
    try:
        config = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
        contracts = config["tool"]["importlinter"]["contracts"]
        spec = next(c for c in contracts if c["type"] == "layers")["layers"]
    except (KeyError, StopIteration):
        return []
    return [[m.strip() for m in layer.replace(":", "|").split("|")] for layer in spec]


def node_id(name: str) -> str:
    return name.replace("causalnav.", "").replace(".", "_").replace(" ", "_").strip("_")


def mermaid(full: bool = False) -> str:
    graph = edges()
    declared = layers()
    ground: set[str] = set()
    if not full:  # the ground floor: the bottom layers that hold only top-level modules
        for layer in reversed(declared):
            if any((LIB / m.split(".")[1]).is_dir() for m in layer):
                break
            ground.update(layer)
    rename = {m: "causalnav.ground floor" for m in ground}

    def name(m: str) -> str:
        return rename.get(m, m)

    collapsed = sorted({(name(a), name(b)) for a, b in graph if name(a) != name(b)})
    nodes = sorted(
        {n for e in collapsed for n in e} | {name(m) for layer in declared for m in layer}
    )
    lines = ["```mermaid", "flowchart TD"]
    placed: set[str] = set()
    for i, layer in enumerate(declared):
        members = [n for n in dict.fromkeys(name(m) for m in layer) if n not in placed]
        if not members:
            continue
        placed.update(members)
        lines.append(f'  subgraph L{i}["layer {i + 1}"]')
        lines += [f'    {node_id(n)}["{n.replace("causalnav.", "")}"]' for n in members]
        lines.append("  end")
    lines += [f'  {node_id(n)}["{n.replace("causalnav.", "")}"]' for n in nodes if n not in placed]
    lines += [f"  {node_id(a)} --> {node_id(b)}" for a, b in collapsed]
    lines.append("```")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--full",
        action="store_true",
        help="show each ground-floor module instead of one 'ground floor' node",
    )
    args = ap.parse_args(argv)
    try:
        print(mermaid(full=args.full))
    except BrokenPipeError:  # e.g. piped into head
        pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
