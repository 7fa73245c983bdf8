"""The package's shape: no import cycles between jaxnav's modules, thin CLIs, tasks in packages of their own."""
import ast
from pathlib import Path

ROOT = Path(__file__).parents[1] / "jaxnav"


def module_name(path: Path) -> str:
  parts = path.relative_to(ROOT.parent).with_suffix("").parts
  return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, modules: set) -> set:
  """The jaxnav modules a file imports, anywhere in it (function-local imports included)."""
  out = set()
  for node in ast.walk(ast.parse(path.read_text())):
    names = []
    if isinstance(node, ast.Import):
      names = [a.name for a in node.names]
    elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
      # `from pkg import mod` imports the module pkg.mod; `from mod import name` the module mod
      names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module
               for a in node.names]
    out |= {n for n in names if n in modules}
  return out


def test_no_module_imports_one_that_imports_it_back():
  files = {module_name(p): p for p in ROOT.rglob("*.py")}
  graph = {m: imports(p, set(files)) - {m} for m, p in files.items()}

  def reaches(start, goal, seen=None):
    seen = set() if seen is None else seen
    for nxt in graph[start] - seen:
      seen.add(nxt)
      if nxt == goal or reaches(nxt, goal, seen):
        return True
    return False
  cycles = sorted(m for m in graph if reaches(m, m))
  assert not cycles, f"modules on an import cycle: {cycles}"
  assert graph["jaxnav.train"] and "jaxnav.tasks" in graph["jaxnav.train"]


def test_clis_are_thin_and_task_free():
  for cli in ("train.py", "eval.py"):
    text = (ROOT / cli).read_text()
    assert len(text.splitlines()) <= 200, cli
    assert "jaxnav.tasks." not in text, cli  # they know the registry, not any task's modules
