"""A run's risk critic against the risk its policy takes, at the fixed start and at random starts.

    python benchmarks/critic_at_starts.py runs/two_rooms_dubins_swept_dual-seed1 [--episodes 100]
        [--starts 12] [--deltas 0.05 0.1] [--out results/critic_at_starts.json]

For the run's last agent (its checkpoint: the policy that training left, not the averaged exported one; the run
folder is copied, never written), at each bound and each start (the scene's fixed start, then ``--starts``
random free points): the critic's estimate ``Q_er(s_0, pi(s_0), Delta)`` (what the policy sees, pessimistic over
an ensemble) against the mean first-touch sum of ``--episodes`` deterministic episodes with the training noise
(an unbiased estimate of the closed-loop risk where ``process_noise_std = risk_noise_std``;
:func:`mjrisk.learn.trainer.evaluate_episode`). It tells a critic that misprices the risk from a policy that keeps a
risk its critic prices right.

Target (a check, not a goal): at the fixed start, the critic within 3 standard errors of the measured risk.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from _report import finish, output_file
from _runs import last_agent

from mjrisk.learn.trainer import Trainer, evaluate_episode


def critic_estimate(trainer: Trainer, obs: np.ndarray, delta: float) -> float:
    with torch.no_grad():
        x = trainer.agent.policy_input(torch.tensor(trainer.norm.obs(obs[:-1])[None], dtype=torch.float32),
                                       torch.tensor([delta], dtype=torch.float32))
        return float(trainer.agent.risk(x, trainer.agent.policy.act(x))[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run", type=Path, help="a run folder with checkpoint.pt")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument("--starts", type=int, default=12)
    parser.add_argument("--deltas", type=float, nargs="+", default=[0.05, 0.1])
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--out", type=output_file, default=Path("results/critic_at_starts.json"))
    args = parser.parse_args()
    if args.episodes < 2 or args.starts < 0:
        parser.error("need --episodes >= 2 and --starts >= 0")
    if not (args.run / "checkpoint.pt").is_file():
        parser.error(f"{args.run} holds no checkpoint.pt")
    torch.set_num_threads(args.threads)
    with last_agent(args.run) as (config, trainer, env):
        inner = env.unwrapped
        rng = np.random.default_rng(3)
        def free_point() -> tuple[float, ...]:
            point = inner.maze.sample_free(rng, inner.scene.radius, avoid=inner.maze.goal,
                                           avoid_radius=inner.goal_radius)
            return tuple(float(v) for v in point)

        starts = [None] + [free_point() for _ in range(args.starts)]
        rows, checks = [], []
        for delta in args.deltas:
            for start in starts:
                options = {"risk_bound": delta} | ({} if start is None else {"start": start})
                critic = critic_estimate(trainer, env.reset(seed=0, options=options)[0], delta)
                touch = np.array([evaluate_episode(trainer.agent, trainer.norm, env, delta, seed=1000 + i,
                                                   start=start)["eval_first_touch"] for i in range(args.episodes)])
                se = float(touch.std(ddof=1) / np.sqrt(len(touch)))
                rows.append({"delta": delta, "start": "fixed" if start is None else list(start), "critic": critic,
                             "measured": float(touch.mean()), "measured_se": se})
                if start is None:
                    checks.append(abs(critic - touch.mean()) <= 3 * se)
                print(f"delta {delta}, start {rows[-1]['start']}: critic {critic:.3f}, measured {touch.mean():.3f} "
                      f"+- {se:.3f}")
            random = [r for r in rows if r["delta"] == delta and r["start"] != "fixed"]
            if random:
                print(f"delta {delta}, {len(random)} random starts: critic {np.mean([r['critic'] for r in random]):.3f}"
                      f", measured {np.mean([r['measured'] for r in random]):.3f} (means)")
    command = [str(args.run), "--episodes", str(args.episodes), "--starts", str(args.starts), "--deltas",
               *map(str, args.deltas)]
    result = {"command": "python benchmarks/critic_at_starts.py " + " ".join(command), "run": str(args.run),
              "epoch": trainer.epoch, "rows": rows,
              "targets": {"critic within 3 se of the measured risk at the fixed start, every Delta": {
                  "target": "all", "measured": f"{sum(checks)} of {len(checks)}", "met": all(checks)}}}
    finish(result, args.out)


if __name__ == "__main__":
    main()
