"""The package's layers, and imports that only run downward (every import of every module, lazy ones included)."""

import ast
from pathlib import Path

import mjrisk

PACKAGE = Path(mjrisk.__file__).resolve().parent
#: Bottom to top. A module may import its own layer and those below; the base modules (standard library only)
#: are below every layer, the command line and the package's front door above them all.
LAYERS = ["sim", "risk", "envs", "learn", "plan", "experiments"]
BASE = {"_io", "_gl", "limits"}
TOP = {"cli", "__init__"}


def layer_of(module: str) -> int:
    """``mjrisk.plan.planner`` -> the index of ``plan``; base modules -1; the top len(LAYERS)."""
    parts = module.split(".")[1:]
    if not parts or parts[0] in TOP:
        return len(LAYERS)
    if parts[0] in BASE:
        return -1
    return LAYERS.index(parts[0])


def imports(path: Path) -> list[tuple[int, str]]:
    tree = ast.parse(path.read_text())
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mjrisk"):
            targets = [node.module] if node.module != "mjrisk" else [f"mjrisk.{a.name}" for a in node.names]
            found += [(node.lineno, t) for t in targets]
        elif isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names if a.name.startswith("mjrisk")]
    return found


def test_every_module_lives_in_a_layer_or_is_a_base_or_top_module():
    flat = {p.stem for p in PACKAGE.glob("*.py")}
    assert flat == BASE | TOP, f"modules outside the layers: {sorted(flat - BASE - TOP)}"
    assert {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()} == set(LAYERS)


def test_imports_only_run_downward():
    upward = []
    for path in sorted(PACKAGE.rglob("*.py")):
        module = ".".join(("mjrisk", *path.relative_to(PACKAGE).with_suffix("").parts))
        if module.endswith(".__init__") and module != "mjrisk.__init__":
            module = module[: -len(".__init__")]
        own = layer_of(module if module != "mjrisk.__init__" else "mjrisk")
        for line, target in imports(path):
            if target == "mjrisk":
                if own < len(LAYERS):
                    upward.append(f"{path.relative_to(PACKAGE)}:{line} imports the package front door")
                continue
            if layer_of(target) > own:
                upward.append(f"{path.relative_to(PACKAGE)}:{line} imports {target}")
    assert not upward, "imports that run upward:\n" + "\n".join(upward)
