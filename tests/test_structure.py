"""The shape of the source tree: imports run one way and form no cycle, and modules
stay small (the shipped text is checked in tests/test_product_text.py)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("hoid", "experiment", "analysis")


def _modules() -> dict[str, Path]:
    mods = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            mods[".".join(parts)] = path
    return mods


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Modules of the three packages that ``name`` imports anywhere in its file (module
    level or inside functions), except under ``if TYPE_CHECKING:``."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    is_pkg = path.name == "__init__.py"
    out: set[str] = set()
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            skip.update(id(n) for n in ast.walk(node))
    for node in ast.walk(tree):
        if id(node) in skip:
            continue
        targets: list[str] = []
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join(pkg + ([base] if base else []))
            targets = [f"{base}.{a.name}" for a in node.names] + [base]
        for t in targets:
            # the longest known module that t names (t may be module.attribute)
            while t and t not in known:
                t = t.rpartition(".")[0]
            if t and t != name:
                out.add(t)
    return out


@pytest.fixture(scope="module")
def graph() -> dict[str, set[str]]:
    mods = _modules()
    known = set(mods)
    g = {}
    for name, path in mods.items():
        # a package's __init__ re-exporting its submodules is not a dependency of them
        g[name] = {t for t in _imports(name, path, known) if not name.startswith(t + ".")}
    return g


def test_imports_run_one_way(graph):
    for name, targets in graph.items():
        top = name.split(".")[0]
        for t in targets:
            ttop = t.split(".")[0]
            if top == "hoid":
                assert ttop == "hoid", f"{name} imports {t}: hoid imports neither experiment nor analysis"
            if top == "analysis" and ttop == "experiment":
                assert t == "experiment.runfile" or t.startswith("experiment.runfile."), \
                    f"{name} imports {t}: analysis reads run files only through experiment.runfile"
            if top == "experiment":
                assert ttop != "analysis", f"{name} imports {t}"


#: The identification method families; each registers itself with hoid.identify.
FAMILIES = ("hoid.nm", "hoid.ssid")


def _family(module: str) -> str | None:
    return next((f for f in FAMILIES if module == f or module.startswith(f + ".")), None)


def test_no_method_family_imports_another(graph):
    # what two families share lives below them: the frequency layer (hoid.frequency) or
    # the method interface (hoid.identify)
    for name, targets in graph.items():
        own = _family(name)
        if own is None:
            continue
        for t in targets:
            other = _family(t)
            assert other in (None, own), f"{name} imports {t}: method families do not import each other"


def test_analysis_and_the_shared_layers_import_no_method_family(graph):
    # analysis, the studies, the frequency layer and the method interface reach the
    # methods only by name through hoid.identify (get_method), never a family module
    users = ("analysis", "hoid.studies", "hoid.frequency", "hoid.identify", "hoid.metrics")
    checked = 0
    for name, targets in graph.items():
        if not any(name == u or name.startswith(u + ".") for u in users):
            continue
        checked += 1
        bad = sorted(t for t in targets if _family(t))
        assert not bad, f"{name} imports {', '.join(bad)}: use hoid.identify (get_method) instead"
    assert checked > 20  # the rule saw the packages it is about


def test_the_frequency_layer_imports_no_method_interface(graph):
    # the frequency layer sits under every method: it knows neither the methods nor
    # their interface, nor the studies
    for name, targets in graph.items():
        if name == "hoid.frequency" or name.startswith("hoid.frequency."):
            bad = sorted(t for t in targets if t.startswith(("hoid.identify", "hoid.studies", "hoid.simulate"))
                         or _family(t))
            assert not bad, f"{name} imports {', '.join(bad)}"


def test_no_import_cycle(graph):
    # Tarjan's strongly connected components over the module graph
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    cycles: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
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
                cycles.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert not cycles, f"import cycles: {cycles}"


def test_no_pygame_outside_the_display_stack(graph):
    for name, path in _modules().items():
        if name.split(".")[0] in ("hoid", "analysis") or name.startswith("experiment.runfile"):
            text = path.read_text(encoding="utf-8")
            assert not re.search(r"^\s*(import|from)\s+pygame", text, re.M), f"{name} imports pygame"


#: modules may be longer only where one compiled kernel cannot be split
LONG_KERNELS: set[str] = set()


def test_modules_stay_small():
    long = {name: n for name, path in _modules().items()
            if (n := len(path.read_text(encoding="utf-8").splitlines())) > 500
            and name not in LONG_KERNELS}
    assert not long, f"modules over 500 lines (split them along their jobs): {long}"


def test_shipped_files_are_found_only_through_hoid_resources():
    # a path built from __file__ works in a checkout and breaks in an installed wheel
    pat = re.compile(r"__file__.*[\"'](data|protocols)[\"']")
    bad = [name for name, path in _modules().items()
           if name != "hoid.resources" and pat.search(path.read_text(encoding="utf-8"))]
    assert not bad, f"modules locating data/ or protocols/ from __file__: {bad}"


_NO_READ_AT_IMPORT = r'''
import builtins, importlib, io, pathlib, pkgutil, sys
root = pathlib.Path(sys.argv[1]).resolve()
reads = []
real_open = builtins.open

def guard(file, *a, **k):
    if isinstance(file, (str, pathlib.PurePath)):
        p = pathlib.Path(file).resolve()
        if (root in p.parents and p.suffix != ".py" and "__pycache__" not in p.parts
                and ".venv" not in p.parts):
            reads.append(str(p.relative_to(root)))
    return real_open(file, *a, **k)

builtins.open = io.open = guard
for pkg in ("hoid", "experiment", "analysis"):
    m = importlib.import_module(pkg)
    for info in pkgutil.walk_packages(m.__path__, pkg + "."):
        if not info.name.endswith("__main__"):
            importlib.import_module(info.name)
print(sorted(set(reads)))
'''


def test_no_module_reads_a_file_at_import():
    # data and protocols are read when used, so that a broken or missing file is one
    # clear error of the command that needs it, not of every import
    import os
    import subprocess
    import sys

    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "PYGAME_HIDE_SUPPORT_PROMPT": "1"}
    out = subprocess.run([sys.executable, "-c", _NO_READ_AT_IMPORT, str(ROOT)], capture_output=True,
                         text=True, env=env, check=True)
    assert out.stdout.strip().splitlines()[-1] == "[]", out.stdout
