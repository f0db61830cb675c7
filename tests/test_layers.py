"""The package's layering: an import may only point to the same or a lower layer.

Every module's imports are read with ``ast`` (lazy imports inside functions and ``try`` blocks
included), resolved to ``sa_gym`` modules, and checked against :data:`LAYERS` (lowest first,
as ``docs/architecture.md`` draws them). ``sa_gym.learning`` further imports no gymnasium,
MuJoCo or other ``sa_gym`` layer than the base.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import sa_gym

ROOT = Path(sa_gym.__file__).parent

#: layers, lowest first; a module belongs to the first prefix that matches it
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("sa_gym._io", "sa_gym._lock", "sa_gym._workers", "sa_gym.paths", "sa_gym.features",
              "sa_gym._registration", "sa_gym.__init__",
              "sa_gym.executors")),  # stdlib at import time; joblib / Ray imported when used
    ("envs", ("sa_gym.envs",)),
    ("operators", ("sa_gym.operators",)),
    ("data", ("sa_gym.data",)),
    ("learning", ("sa_gym.learning",)),
    ("assist", ("sa_gym.assist",)),
    ("wrappers", ("sa_gym.wrappers",)),
    ("teleop", ("sa_gym.teleop",)),  # devices, HumanOperator, the live window, replay
    ("bench", ("sa_gym.bench",)),  # below the studies: they report throughput measured in the run
    ("evaluation", ("sa_gym.evaluation", "sa_gym.rollout", "sa_gym.soak")),
    ("study", ("sa_gym.study",)),  # user studies: protocol, runner, report (uses the studies' stats)
    ("training", ("sa_gym.training",)),
    ("reproduce", ("sa_gym.reproduce",)),
    ("cli", ("sa_gym.cli", "sa_gym.__main__")),
)
RANK = {name: i for i, (name, _) in enumerate(LAYERS)}
#: what ``sa_gym.learning`` may import besides itself: numpy / scipy / scikit-learn land
LEARNING_FORBIDDEN = ("gymnasium", "mujoco")


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__" and len(parts) > 1 and parts[:-1] != ["sa_gym"]:
        parts = parts[:-1]
    return ".".join(parts)


def layer_of(module: str) -> str:
    if module == "sa_gym":
        return "base"
    for name, prefixes in LAYERS:
        if any(module == p or module.startswith(p + ".") for p in prefixes):
            return name
    raise KeyError(f"{module} belongs to no layer: add it to LAYERS in tests/test_layers.py "
                   "and to the layer drawing of docs/architecture.md")


def imports_of(path: Path, source: str | None = None) -> list[tuple[int, str]]:
    """``(line, module)`` for every import in the file (or in ``source``, read as if it were
    that file), resolved to absolute module names."""
    module = _module_name(path)
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    source = path.read_text(encoding="utf-8") if source is None else source
    out = []
    for node in ast.walk(ast.parse(source, filename=str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            out.append((node.lineno, target))
            for a in node.names:  # ``from sa_gym import evaluation`` imports the submodule
                sub = ROOT.parent / f"{target}.{a.name}".replace(".", "/")
                if target.startswith("sa_gym") and (sub.is_dir() or sub.with_suffix(".py").exists()):
                    out.append((node.lineno, f"{target}.{a.name}"))
    return out


MODULES = sorted(p for p in ROOT.rglob("*.py"))


def test_every_module_has_a_layer():
    for p in MODULES:
        layer_of(_module_name(p))


@pytest.mark.parametrize("path", MODULES, ids=[_module_name(p) for p in MODULES])
def test_imports_point_down(path):
    module = _module_name(path)
    mine = layer_of(module)
    bad = []
    for line, target in imports_of(path):
        if target.split(".")[0] != "sa_gym" or target == "sa_gym":
            continue
        theirs = layer_of(target)
        if RANK[theirs] > RANK[mine]:
            bad.append(f"{path.relative_to(ROOT.parent)}:{line} imports {target} ({mine} -> {theirs})")
        if mine == "learning" and theirs not in ("learning", "base"):
            bad.append(f"{path.relative_to(ROOT.parent)}:{line} imports {target}: sa_gym.learning "
                       "may import only the base layer")
    assert not bad, "imports from a lower layer to a higher one:\n" + "\n".join(bad)


@pytest.mark.parametrize("path", [p for p in MODULES if _module_name(p).startswith("sa_gym.learning")],
                         ids=lambda p: _module_name(p))
def test_learning_needs_neither_gymnasium_nor_mujoco(path):
    bad = [f"{path.name}:{line} imports {t}" for line, t in imports_of(path)
           if t.split(".")[0] in LEARNING_FORBIDDEN]
    assert not bad, bad


def test_the_checker_sees_lazy_relative_and_submodule_imports():
    """The checker itself: imports inside a function, relative ones and ``from package import
    submodule`` are all found and resolved."""
    src = ("def f():\n    from sa_gym.cli import main\n    from ..wrappers import latency\n"
           "    from sa_gym import reproduce\n")
    found = {t for _, t in imports_of(ROOT / "envs" / "probe.py", source=src)}
    assert {"sa_gym.cli", "sa_gym.wrappers", "sa_gym.wrappers.latency", "sa_gym.reproduce"} <= found
