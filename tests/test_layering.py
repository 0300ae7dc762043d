"""The layering of graspd/, read from the ``ast`` of every module: imports flow one way.

The rules (the target of issue 9; the README's "Where things are" lists them per package):

* the shared top level (errors, plan, calibration, checks, config/, kinematics, logs) imports
  only itself;
* vision imports only the shared top level; planner only that and vision;
* protocol imports only graspd.errors; rpc of graspd only logs and checks (domain-free);
* the daemon reaches graspd.fake only through graspd.drivers.factory;
* in drivers/, only factory.py imports graspd.fake or reads graspd.config;
* fake imports no drivers, daemon, rpc or cli, and of the planner only its plane geometry;
* no cycles between the layer packages; at most 8 modules at the top of graspd/.

Every import counts, also those inside functions and under ``TYPE_CHECKING``: a deferred
import is still a dependency. The checker runs on module sources, so the tests at the end feed
it synthetic violations to show that each rule can fail.
"""

from __future__ import annotations

import ast
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import pytest

import graspd

PACKAGE = Path(graspd.__file__).resolve().parent
SHARED_MODULES = frozenset({"graspd", "graspd.errors", "graspd.plan", "graspd.calibration",
                            "graspd.checks", "graspd.kinematics", "graspd.logs"})
# rpc is domain-free: of the shared top level it may use only these (logging, value checks).
RPC_MAY_USE = frozenset({"graspd.logs", "graspd.checks"})


def shared(module: str) -> bool:
    """One of the shared top-level modules, or the config package."""
    return module in SHARED_MODULES or _in(module, "graspd.config")
MAX_TOP_LEVEL_MODULES = 8

Imports = dict[str, set[str]]  # module -> the graspd modules it imports
Rule = Callable[[Imports], list[str]]  # the violations, "importer -> imported"


def sources_of(package: Path) -> dict[str, str]:
    """Module name -> source of every module under ``package`` (named from its parent)."""
    out = {}
    for path in sorted(package.rglob("*.py")):
        parts = path.relative_to(package.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        out[name] = path.read_text(encoding="utf-8")
    return out


def imports_of(sources: Mapping[str, str]) -> Imports:
    """Per module, the graspd modules it imports (``from graspd import x`` means graspd.x)."""
    packages = {m.rpartition(".")[0] for m in sources}
    out: Imports = {}
    for name, text in sources.items():
        found: set[str] = set()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = _absolute(name, node, name in packages)
                for a in node.names:
                    found.add(f"{base}.{a.name}" if f"{base}.{a.name}" in sources else base)
        out[name] = {m for m in found if m == "graspd" or m.startswith("graspd.")}
    return out


def _absolute(importer: str, node: ast.ImportFrom, is_package: bool) -> str:
    if not node.level:
        return node.module or ""
    parts = importer.split(".")
    base = parts[:len(parts) - node.level + (1 if is_package else 0)]
    return ".".join([*base, *([node.module] if node.module else [])])


def _in(module: str, package: str) -> bool:
    return module == package or module.startswith(package + ".")


def _only(layer: str, allowed: Callable[[str], bool]) -> Rule:
    """Modules in ``layer`` import only what ``allowed`` accepts (and their own layer)."""
    def rule(imports: Imports) -> list[str]:
        return [f"{m} -> {t}" for m, ts in sorted(imports.items()) if _in(m, layer)
                for t in sorted(ts) if not _in(t, layer) and not allowed(t)]
    return rule


def _never(layer: str, forbidden: tuple[str, ...], unless: str = "") -> Rule:
    """Modules in ``layer`` (but ``unless``) import nothing in the ``forbidden`` packages."""
    def rule(imports: Imports) -> list[str]:
        return [f"{m} -> {t}" for m, ts in sorted(imports.items())
                if _in(m, layer) and m != unless
                for t in sorted(ts) if any(_in(t, f) for f in forbidden)]
    return rule


def _layers(modules: Iterable[str]) -> set[str]:
    """The layer packages: graspd.X for every graspd.X.Y."""
    return {".".join(m.split(".")[:2]) for m in modules if m.count(".") >= 2}


def shared_only(imports: Imports) -> list[str]:
    """The shared top level imports nothing but itself."""
    return [f"{m} -> {t}" for m, ts in sorted(imports.items()) if shared(m)
            for t in sorted(ts) if not shared(t)]


def cycles(imports: Imports) -> list[str]:
    """The layer packages that import each other, directly or round a loop."""
    layers = _layers(imports)

    def layer_of(module: str) -> str | None:
        top = ".".join(module.split(".")[:2])
        return top if top in layers else None

    graph: dict[str, set[str]] = {}
    for m, ts in imports.items():
        a = layer_of(m)
        if a is not None:
            graph.setdefault(a, set()).update(
                b for b in map(layer_of, ts) if b is not None and b != a)

    def reach(start: str) -> set[str]:
        seen: set[str] = set()
        todo = list(graph.get(start, ()))
        while todo:
            n = todo.pop()
            if n not in seen:
                seen.add(n)
                todo.extend(graph.get(n, ()))
        return seen

    return sorted({" <-> ".join(sorted({a, *(b for b in reach(a) if a in reach(b))}))
                   for a in graph if a in reach(a)})


def top_level(imports: Imports) -> list[str]:
    """graspd/ holds at most MAX_TOP_LEVEL_MODULES modules (its __init__ counts) at its top."""
    layers = _layers(imports)
    top = sorted(m for m in imports if m.count(".") <= 1 and m not in layers)
    return ([f"{len(top)} top-level modules: {', '.join(top)}"]
            if len(top) > MAX_TOP_LEVEL_MODULES else [])


RULES: dict[str, Rule] = {
    "shared top level imports only itself": shared_only,
    "vision imports only the shared top level": _only("graspd.vision", shared),
    "planner imports only the shared top level and vision": _only(
        "graspd.planner", lambda t: shared(t) or _in(t, "graspd.vision")),
    "protocol imports only graspd.errors": _only("graspd.protocol",
                                                 lambda t: t == "graspd.errors"),
    "rpc imports nothing of graspd outside rpc but logs and checks": _only(
        "graspd.rpc", lambda t: t in RPC_MAY_USE),
    "daemon reaches fake only through drivers.factory": _never("graspd.daemon",
                                                               ("graspd.fake",)),
    "drivers import fake only in factory.py": _never("graspd.drivers", ("graspd.fake",),
                                                     unless="graspd.drivers.factory"),
    "drivers read config only in factory.py": _never("graspd.drivers", ("graspd.config",),
                                                     unless="graspd.drivers.factory"),
    "fake imports no drivers, daemon, rpc, cli": _never(
        "graspd.fake", ("graspd.drivers", "graspd.daemon", "graspd.rpc", "graspd.cli")),
    "fake uses only the plane geometry of the planner": _only(
        "graspd.fake", lambda t: not _in(t, "graspd.planner") or t in {
            "graspd.planner", "graspd.planner.geometry"}),
    "no cycles between layer packages": cycles,
    "at most 8 modules at the top of graspd": top_level,
}

@pytest.fixture(scope="module")
def tree_imports() -> Imports:
    return imports_of(sources_of(PACKAGE))


@pytest.mark.parametrize("rule", list(RULES))
def test_graspd_keeps_the_layering_rule(rule: str, tree_imports: Imports) -> None:
    assert RULES[rule](tree_imports) == []


def test_the_checker_sees_the_whole_tree(tree_imports: Imports) -> None:
    assert {"graspd.errors", "graspd.planner.pipeline", "graspd.drivers.factory",
            "graspd.planner.hands.base"} <= set(tree_imports)
    assert "graspd.vision.moments" in tree_imports["graspd.vision.contours"]


CLEAN = {
    "graspd": "",
    "graspd.errors": "",
    "graspd.config": "from graspd.errors import InputError",
    "graspd.vision": "",
    "graspd.vision.io": "from graspd import config\nfrom . import io",
    "graspd.planner": "",
    "graspd.planner.geometry": "import numpy as np\nfrom graspd.vision import io",
    "graspd.protocol": "",
    "graspd.protocol.codec": "from graspd.errors import InputError",
    "graspd.rpc": "",
    "graspd.rpc.server": "from graspd.rpc import jsonrpc\nfrom .jsonrpc import x",
    "graspd.rpc.jsonrpc": "",
    "graspd.fake": "",
    "graspd.fake.world": "from graspd.planner.geometry import cross2\nfrom graspd import errors",
    "graspd.drivers": "",
    "graspd.drivers.factory": "from graspd.fake.world import World\nimport graspd.config",
    "graspd.drivers.serial": "from graspd.protocol import codec",
    "graspd.daemon": "",
    "graspd.daemon.service": "def f():\n    from graspd.drivers.factory import make_hand",
}

VIOLATIONS = {
    "shared top level imports only itself": ("graspd.errors", "from graspd.rpc import x"),
    "vision imports only the shared top level": ("graspd.vision.io",
                                                 "from graspd.planner import geometry"),
    "planner imports only the shared top level and vision": (
        "graspd.planner.geometry", "from graspd.fake.world import World"),
    "protocol imports only graspd.errors": ("graspd.protocol.codec", "import graspd.config"),
    "rpc imports nothing of graspd outside rpc but logs and checks": ("graspd.rpc.server",
                                                  "from graspd import errors"),
    "daemon reaches fake only through drivers.factory": (
        "graspd.daemon.service", "def f():\n    from ..fake import world"),
    "drivers import fake only in factory.py": ("graspd.drivers.serial",
                                               "from graspd.fake.world import World"),
    "drivers read config only in factory.py": (
        "graspd.drivers.serial", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
        "    from graspd.config import HandConfig"),
    "fake imports no drivers, daemon, rpc, cli": ("graspd.fake.world",
                                                  "from graspd.drivers import serial"),
    "fake uses only the plane geometry of the planner": ("graspd.fake.world",
                                                         "import graspd.planner.pipeline"),
    "no cycles between layer packages": ("graspd.vision.io", "from graspd.fake import world"),
    "at most 8 modules at the top of graspd": ("graspd.extra", ""),
}


def test_a_clean_synthetic_tree_passes_every_rule() -> None:
    imports = imports_of(CLEAN)
    assert {r: RULES[r](imports) for r in RULES} == {r: [] for r in RULES}
    assert imports["graspd.vision.io"] == {"graspd.config", "graspd.vision.io"}
    assert imports["graspd.rpc.server"] == {"graspd.rpc.jsonrpc"}


@pytest.mark.parametrize("rule", list(RULES))
def test_the_checker_fails_on_a_synthetic_violation(rule: str) -> None:
    assert set(VIOLATIONS) == set(RULES)
    module, text = VIOLATIONS[rule]
    sources = {**CLEAN, module: text}
    if rule.startswith("at most"):
        sources.update({f"graspd.m{i}": "" for i in range(MAX_TOP_LEVEL_MODULES)})
    found = RULES[rule](imports_of(sources))
    assert found
    assert any(module in v or module.rpartition(".")[0] in v for v in found), found
