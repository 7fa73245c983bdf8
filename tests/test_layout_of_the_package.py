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
      names = [f"{node.module}.{a.name}" if f"{node.module}.{a.name}" in modules else node.module for a in node.names]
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


CLIS = ("jaxnav.train", "jaxnav.eval", "jaxnav.benchmark", "jaxnav.scenes")


def cli_side(module: str) -> bool:
  """The CLIs and each task's run modules (run.py, *_run.py: what `python -m jaxnav.train` calls)."""
  last = module.split(".")[-1]
  return module in CLIS or bool(task_of(module)) and (last == "run" or last.endswith("_run"))


def test_the_benches_import_library_functions_only():
  """The benches race what the library exports (trainers, envs, networks), never a CLI-side module."""
  files = {module_name(p): p for p in ROOT.rglob("*.py")}
  bench = [m for m in files if m == "jaxnav.bench" or m.startswith("jaxnav.bench.")]
  leaks = [f"{m} -> {dep}" for m in bench for dep in imports(files[m], set(files)) if cli_side(dep)]
  assert not leaks, f"a bench importing a CLI-side module: {leaks}"


def test_no_task_reads_its_config_by_name_lookup():
  """Configs are typed: no getattr/hasattr in the task packages (a function takes the part of a config it reads)."""
  calls = []
  for path in (ROOT / "tasks").rglob("*.py"):
    for node in ast.walk(ast.parse(path.read_text())):
      if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id in ("getattr", "hasattr"):
        calls.append(f"{path.relative_to(ROOT.parent)}:{node.lineno} {node.func.id}")
  assert not calls, f"name lookups in the task packages: {calls}"


def task_of(module: str) -> str | None:
  """'objnav' for jaxnav.tasks.objnav and its modules; None outside the task packages (the registry included)."""
  parts = module.split(".")
  return parts[2] if len(parts) > 2 and parts[1] == "tasks" else None


def test_no_task_imports_another_and_no_cli_or_shared_module_imports_a_task():
  """A task package uses the shared layers only; the CLIs (scenes included) and the shared layers know no task:
  only the registry (jaxnav.tasks) and the bench, which races the tasks' own programs, may import them."""
  files = {module_name(p): p for p in ROOT.rglob("*.py")}
  crossing, shared = [], []
  for m, p in files.items():
    for dep in imports(p, set(files)):
      mine, theirs = task_of(m), task_of(dep)
      if theirs and mine and mine != theirs:
        crossing.append(f"{m} -> {dep}")
      if theirs and not mine and m != "jaxnav.tasks" and not (m == "jaxnav.bench" or m.startswith("jaxnav.bench.")):
        shared.append(f"{m} -> {dep}")
  assert not crossing, f"a task importing another: {crossing}"
  assert not shared, f"a CLI or shared module importing a task: {shared}"
