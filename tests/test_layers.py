"""The layer rule of docs/design.md §1, read off the source (top-level and lazy imports alike): envs/ never
imports harc_marl or torch, harc_marl/ never imports envs/ or trainers/ and has no import cycle, and
harc_marl/config.py imports nothing of the package."""

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path) -> set[str]:
    """Every module `path` imports, wherever the import statement is (functions included)."""
    tree = ast.parse(path.read_text(), str(path))
    package = module_name(path).rsplit(".", 0 if path.name == "__init__.py" else 1)[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative import
                base = ".".join(
                    package.split(".")[: len(package.split(".")) - node.level + 1] + ([base] if base else [])
                )
            out.add(base)
            out |= {f"{base}.{a.name}" for a in node.names}  # `from pkg import module`
    return out


def package_modules(package: str) -> dict[str, set[str]]:
    return {module_name(p): imports(p) for p in sorted((ROOT / package).rglob("*.py"))}


def test_envs_import_neither_the_learner_nor_torch():
    for module, imported in package_modules("envs").items():
        bad = sorted(m for m in imported if m.split(".")[0] in ("harc_marl", "torch", "trainers"))
        assert not bad, f"{module} imports {bad}"


def test_harc_marl_never_imports_envs_or_trainers_and_config_imports_nothing_of_it():
    graph = package_modules("harc_marl")
    for module, imported in graph.items():
        bad = sorted(m for m in imported if m.split(".")[0] in ("envs", "trainers", "benchmarks"))
        assert not bad, f"{module} imports {bad}"
    assert not [m for m in graph["harc_marl.config"] if m.startswith("harc_marl")]


def test_harc_marl_has_no_import_cycle():
    graph = package_modules("harc_marl")
    edges = {m: {d for d in imported if d in graph and d != m} for m, imported in graph.items()}
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(edges[m]):
            if state.get(d) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(d) :] + [d]))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)


def test_the_cycle_check_finds_a_cycle(tmp_path, monkeypatch):
    """The check is not vacuous: two modules importing each other lazily are found."""
    pkg = tmp_path / "harc_marl"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from harc_marl import b\n")
    (pkg / "b.py").write_text("import harc_marl.a\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    try:
        test_harc_marl_has_no_import_cycle()
    except AssertionError as err:
        assert "harc_marl.a -> harc_marl.b -> harc_marl.a" in str(err)
    else:
        raise AssertionError("the cycle between harc_marl.a and harc_marl.b was not found")


LOSS_MODULES = ("hybrid", "harc", "harc_joint", "hilserl")
PREPARED_BY_THE_CORE = {"encode", "cat", "features", "grasp_reward", "bootstrap_mask", "critic_batch", "actor_batch"}


def test_the_losses_read_what_the_core_hands_them_and_never_call_back_for_it():
    """docs/design.md §3.4: features, r_grasp and the mask come in a LossBatch; a loss set never asks the core
    to encode, concatenate or build a reward or mask."""
    for name in LOSS_MODULES:
        path = ROOT / "harc_marl" / "agents" / f"{name}.py"
        calls = {
            node.func.attr
            for node in ast.walk(ast.parse(path.read_text()))
            if isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and isinstance(node.func.value, ast.Name)
            and node.func.value.id == "core"
        }
        assert not calls & PREPARED_BY_THE_CORE, f"{path.name} calls core.{sorted(calls & PREPARED_BY_THE_CORE)}"
