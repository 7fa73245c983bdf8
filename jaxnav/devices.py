"""Scale-out with JAX's own runtime: agents sharded over a 1-D device mesh; multi-host via jax.distributed."""

import os

import jax
import numpy as np
from jax.sharding import Mesh, NamedSharding, PartitionSpec

AXIS = "agents"


def check(devices: int, batch: int, what: str = "agents") -> None:
  """Raises ValueError (one line) unless `batch` (agents, or envs) split evenly over `devices` available devices."""
  have = jax.device_count()
  if devices > have:
    hint = " (on CPU: XLA_FLAGS=--xla_force_host_platform_device_count=N)" if jax.default_backend() == "cpu" else ""
    raise ValueError(f"--devices {devices}: only {have} device{'s' * (have > 1)} available{hint}")
  if batch % devices:
    raise ValueError(f"--devices {devices}: the batch of {batch} {what} does not divide evenly over {devices} devices")


def cores() -> int:
  """The CPU cores this process may run on: the host devices a CPU run splits its batch over by default."""
  return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def use_host_devices(n: int) -> None:
  """On a CPU, `n` host devices (--devices N needs them), unless XLA_FLAGS already sets how many: set before jax
  starts its backend; a no-op for accelerators."""
  flags = os.environ.get("XLA_FLAGS", "")
  if n > 1 and "host_platform_device_count" not in flags:
    os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={n}"


def exact_matmuls(backend: str | None = None) -> None:
  """float32 matmuls computed in float32 on an accelerator (a GPU's default is TF32, a 10-bit mantissa, which moves
  the MJX physics away from MuJoCo C's the CLIs compare it with); a CPU computes them so already, and its programs
  stay as they are. Call before the first program is traced."""
  if (backend or jax.default_backend()) != "cpu":
    jax.config.update("jax_default_matmul_precision", "highest")


def fitting(batch: int) -> int:
  """The most devices, of all there are (every process's), that split `batch` evenly."""
  return max(d for d in range(1, jax.device_count() + 1) if batch % d == 0)


def agent_sharding(devices: int, like):
  """A pytree like `like` of NamedShardings: leading (agent) axis split over `devices` devices, scalars
  replicated. Over processes, the mesh spans every process's devices (jax.devices() is global)."""
  mesh = Mesh(jax.devices()[:devices], (AXIS,))
  return jax.tree_util.tree_map(lambda x: NamedSharding(mesh, PartitionSpec(AXIS) if x.ndim else PartitionSpec()), like)


def batch_sharding(devices: int, like, axis: int):
  """A pytree like `like` of NamedShardings splitting each leaf's `axis` over `devices` devices (leaves with
  fewer axes replicated): a batch of envs inside per-seed states."""
  mesh = Mesh(jax.devices()[:devices], (AXIS,))
  split = PartitionSpec(*([None] * axis), AXIS)
  return jax.tree_util.tree_map(lambda x: NamedSharding(mesh, split if x.ndim > axis else PartitionSpec()), like)


def replicated(sharding_tree, like):
  """A pytree like `like` of shardings that replicate over the mesh of (any leaf of) `sharding_tree`."""
  mesh = jax.tree_util.tree_leaves(sharding_tree)[0].mesh
  return jax.tree_util.tree_map(lambda _: NamedSharding(mesh, PartitionSpec()), like)


def initialize_distributed(coordinator, num_processes: int, process_id: int) -> None:
  """jax.distributed.initialize, so jax.devices() lists every process's devices. A None coordinator and a process
  id of -1 are read from $JAX_COORDINATOR_ADDRESS or a detected cluster (SLURM, Open MPI, ...)."""
  jax.distributed.initialize(coordinator, num_processes, None if process_id < 0 else process_id)


def to_host(tree):
  """`tree` as numpy on every process: the shards of other processes gathered (a collective: every process
  calls it). Typed PRNG keys travel as their key data."""
  if jax.process_count() == 1:
    return jax.device_get(tree)
  from jax.experimental import multihost_utils

  def gather(x):
    if jax.dtypes.issubdtype(x.dtype, jax.dtypes.prng_key):
      impl = jax.random.key_impl(x)
      return jax.random.wrap_key_data(multihost_utils.process_allgather(jax.random.key_data(x), tiled=True), impl=impl)
    return multihost_utils.process_allgather(x, tiled=True)

  return jax.tree_util.tree_map(gather, tree)


def process_index() -> int:
  """This process's index in the job (0 on one host)."""
  return jax.process_index()


def is_primary() -> bool:
  """Whether this process writes the run's files (process 0 of a multi-host job; always, on one host)."""
  return jax.process_index() == 0


def any_process(flag: bool) -> bool:
  """Whether `flag` holds on any process (a collective), so that all of them stop at the same chunk."""
  if jax.process_count() == 1:
    return flag
  from jax.experimental import multihost_utils

  return bool(multihost_utils.process_allgather(np.array(flag)).any())
