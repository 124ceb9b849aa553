"""The package's layers: every import inside soda_bench, the lazy ones in functions too, goes
down this order, never up or sideways. The experiments' role packages are layers of their own
(``soda_bench/experiments/__init__.py`` says what each is for)."""

import ast
from pathlib import Path

import soda_bench

PACKAGE = Path(soda_bench.__file__).parent

# Lowest first. A unit is a top-level module or package of soda_bench, or one of the
# experiments' role packages; it may import itself and any unit of a lower layer.
LAYERS = [
    ["errors"],
    ["atomic", "yaml_strict", "protocol", "jit"],
    ["world"],  # the compiled kinematic world: below envs and agents, imports neither
    ["noise"],  # the compiled real-world challenge, on the world
    ["envs"],
    ["agents"],  # only envs' data modules (config, layouts), never MuJoCo (test_agent.py)
    ["policies", "wrappers", "video", "dmc"],
    ["a0_optimum"],
    ["experiments.lineup"],
    ["experiments.design"],
    ["experiments.records"],
    ["experiments.analysis"],
    ["experiments.running"],
    ["experiments.tracks"],
    ["experiments"],  # its __init__: a docstring
    ["measure"],
    ["cli"],
]
RANK = {unit: i for i, layer in enumerate(LAYERS) for unit in layer}


def _unit(dotted: str) -> str:
    parts = dotted.split(".")[1:]  # without "soda_bench"
    if parts[:1] == ["experiments"] and len(parts) >= 2:
        if (PACKAGE / "experiments" / parts[1]).is_dir():
            return f"experiments.{parts[1]}"
        return "experiments"
    return parts[0] if parts else ""


def _module(path: Path) -> tuple[str, list[str]]:
    parts = ["soda_bench", *path.relative_to(PACKAGE).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
        return ".".join(parts), parts
    return ".".join(parts), parts[:-1]


def _exists(dotted: str) -> bool:
    rel = Path(*dotted.split(".")[1:])
    return (PACKAGE / rel).with_suffix(".py").is_file() or (PACKAGE / rel / "__init__.py").is_file()


def _imports(path: Path) -> set[str]:
    _, package = _module(path)
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != "soda_bench":
                continue
            # `from . import figures` imports a module: count the module, not its package
            named = [f"{target}.{a.name}" for a in node.names if _exists(f"{target}.{a.name}")]
            found |= set(named) or {target}
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "soda_bench"}
    return found


def _edges() -> list[tuple[str, str, str]]:
    edges = []
    for path in sorted(PACKAGE.rglob("*.py")):
        name, _ = _module(path)
        if name == "soda_bench":
            continue  # the facade (soda_bench.SODA, registration): above everything
        for target in _imports(path):
            if target == "soda_bench":
                continue  # `from .. import __version__`: the facade's constants
            edges.append((name, _unit(name), _unit(target)))
    return edges


def test_every_unit_has_a_layer():
    units = {unit for _, unit, _ in _edges()} | {target for *_, target in _edges()}
    assert units <= set(RANK), f"units with no layer: {sorted(units - set(RANK))}"


def test_imports_go_down_the_layers_only():
    bad = [
        f"{module} imports {target} (layer {RANK[target]}, its own {RANK[unit]})"
        for module, unit, target in _edges()
        if unit != target and RANK[target] >= RANK[unit]
    ]
    assert not bad, "\n".join(sorted(set(bad)))


def test_the_check_sees_lazy_imports():
    # `reproduce` writes the report at its end with an import inside the function: the test
    # must see such imports, or a cycle could hide in them.
    edges = {(m, t) for m, _, t in _edges()}
    assert ("soda_bench.experiments.running.runner", "experiments.analysis") in edges
