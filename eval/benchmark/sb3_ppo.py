"""An outside client of objnav-v1: Stable-Baselines3's PPO trained through jaxnav's gymnasium env
(`gymnasium.make("jaxnav/ObjectNav-v0")`, one house and target per episode, SAVN's reward), then scored on the
benchmark's stored episodes by `jaxnav.benchmark.evaluate` with its `predict` as the policy. A feed-forward
MultiInputPolicy with SB3's defaults but the entropy bonus; no tuning: it shows that a policy jaxnav did not train
is scored like one it did.

  pip install -e ".[sb3]"
  python eval/benchmark/sb3_ppo.py --steps 200000 --out eval/benchmark/objnav-v1/sb3_ppo
"""

import argparse
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

import jaxnav  # noqa: F401  (registers jaxnav/ObjectNav-v0)
import jaxnav.benchmark as benchmark


def main(argv=None) -> int:
  p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
  p.add_argument("--steps", type=int, default=200_000, help="env steps of PPO training")
  p.add_argument("--envs", type=int, default=8, help="gymnasium envs stepped together (SB3's DummyVecEnv)")
  p.add_argument("--seed", type=int, default=0)
  p.add_argument("--split", default="test", help="the benchmark split scored")
  p.add_argument("--out", required=True, help="folder for the results row")
  args = p.parse_args(argv)
  if args.steps < 1 or args.envs < 1:
    print("error: --steps and --envs must be at least 1", file=sys.stderr)
    return 2
  out = Path(args.out)
  if out.exists() and any(out.iterdir()):
    print(f"error: {out} exists and is not empty", file=sys.stderr)
    return 2
  torch.set_num_threads(1)  # a small MLP: threads cost more than they give here
  envs = make_vec_env(lambda: gym.make("jaxnav/ObjectNav-v0"), n_envs=args.envs, seed=args.seed)
  model = PPO("MultiInputPolicy", envs, n_steps=256, batch_size=512, ent_coef=0.01, seed=args.seed, verbose=0)
  t0 = time.perf_counter()
  model.learn(total_timesteps=args.steps, progress_bar=False)
  train_s = time.perf_counter() - t0
  print(f"[sb3] PPO trained for {args.steps:,} env steps in {train_s:.0f} s", flush=True)
  command = benchmark.command(["eval/benchmark/sb3_ppo.py", *(sys.argv[1:] if argv is None else argv)])
  row = benchmark.evaluate(
    lambda obs: model.predict(obs, deterministic=True)[0],
    "objnav-v1",
    args.split,
    batched=True,
    agent="sb3_ppo",
    command=command,
    source={"library": "stable-baselines3", "policy": "MultiInputPolicy", "env_steps": args.steps, "train_s": train_s},
  )
  print(f"[objnav-v1] sb3_ppo: {benchmark.summary_line(row)}")
  out.mkdir(parents=True, exist_ok=True)
  (out / "config.json").write_text(json.dumps(vars(args), indent=2) + "\n")
  print(f"wrote {', '.join(map(str, benchmark.write_rows([row], out)))}")
  return 0


if __name__ == "__main__":
  sys.exit(main())
