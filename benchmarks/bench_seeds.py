"""Several seeds at once: agents batched into one process's products, against separate processes.

    python benchmarks/bench_seeds.py [--updates 200] [--repeats 5]

The question of issue 11: does training K seeds as one batched ensemble (every network of K agents one ensemble,
so each matrix product serves all K) beat running the seeds one after another? The batched update here is a
prototype with the risk-SAC update's networks, sizes and FLOPs (policy, twin Q, risk critic and their targets,
temperature; the paper's penalty) and its structure (one backward for the critics, one for the actors); it is
not the trainer's code. Measured in the same run, at the same total threads:

- ``sequential``: the trainer's own update, one seed, ``--threads`` threads (K seeds one after another run at
  this rate);
- ``batched K``: the prototype with K agents, total agent-updates per second;
- ``pool``: the trainer's update in ``--threads`` processes of one thread each, at once (:mod:`mjrisk.learn.pool`).

Target (issue 11): K = 3 batched >= 2x sequential. Writes ``results/bench_seeds.json``.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import statistics
import tempfile
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from _report import finish, output_file

from mjrisk.learn.config import TrainConfig, resolve_config
from mjrisk.learn.cpu import usable_cpus
from mjrisk.learn.sac import ensemble_mlp

RESULTS = Path(__file__).resolve().parent.parent / "results" / "bench_seeds.json"
B, OBS, ACT, HIDDEN = 256, 6, 2, (256, 256)


class BatchedAgents(torch.nn.Module):
    """K risk-SAC agents, every network an ensemble over agents (twin Q: 2K members)."""

    def __init__(self, k: int):
        super().__init__()
        self.k = k
        self.pi = ensemble_mlp(k, OBS + 1, HIDDEN, 2 * ACT)
        self.q, self.q_target = (ensemble_mlp(2 * k, OBS + 1 + ACT, HIDDEN, 1) for _ in range(2))
        self.er, self.er_target = (ensemble_mlp(k, OBS + 1 + ACT, HIDDEN, 1) for _ in range(2))
        self.log_alpha = torch.nn.Parameter(torch.zeros(k, 1))
        for p in (*self.q_target.parameters(), *self.er_target.parameters()):
            p.requires_grad_(False)
        self.opt_pi, self.opt_q, self.opt_er = (torch.optim.Adam(m.parameters(), fused=True)
                                                for m in (self.pi, self.q, self.er))
        self.opt_alpha = torch.optim.Adam([self.log_alpha], fused=True)

    def sample(self, x):
        mean, log_std = self.pi(x).chunk(2, -1)
        log_std = log_std.clamp(-20, 2)
        noise = torch.randn(mean.shape)
        u = mean + log_std.exp() * noise
        logp = (-0.5 * noise.pow(2) - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
        return torch.tanh(u), logp - (2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(-1)

    def twin(self, net, xa):  # (K, B, in) -> (2, K, B)
        return net(xa.repeat(2, 1, 1)).view(2, self.k, -1)

    def update(self, obs, act, rew, next_obs, term, delta, next_delta, risk):
        alpha = self.log_alpha.exp().detach()
        x, x_next = torch.cat([obs, delta[..., None]], -1), torch.cat([next_obs, next_delta[..., None]], -1)
        with torch.no_grad():
            a_next, logp_next = self.sample(x_next)
            xa_next = torch.cat([x_next, a_next], -1)
            y_q = rew + 0.99 * (1 - term) * (self.twin(self.q_target, xa_next).min(0).values - alpha * logp_next)
            y_er = risk + (1 - risk) * (1 - term) * torch.sigmoid(self.er_target(xa_next)[..., 0])
        xa = torch.cat([x, act], -1)
        loss_q = (self.twin(self.q, xa) - y_q).pow(2).mean(-1).sum()
        loss_er = F.binary_cross_entropy_with_logits(self.er(xa)[..., 0], y_er, reduction="none").mean(-1).sum()
        for opt in (self.opt_q, self.opt_er):
            opt.zero_grad(set_to_none=True)
        (loss_q + loss_er).backward()
        for opt in (self.opt_q, self.opt_er):
            opt.step()
        for p in (*self.q.parameters(), *self.er.parameters()):
            p.requires_grad_(False)
        a, logp = self.sample(x)
        xa_pi = torch.cat([x, a], -1)
        loss_pi = (alpha * logp - self.twin(self.q, xa_pi).min(0).values
                   + 10.0 * F.relu(torch.sigmoid(self.er(xa_pi)[..., 0]) - delta))
        loss_alpha = -(self.log_alpha * (logp.detach() - ACT)).mean(-1).sum()
        for opt in (self.opt_pi, self.opt_alpha):
            opt.zero_grad(set_to_none=True)
        (loss_pi.mean(-1).sum() + loss_alpha).backward()
        for opt in (self.opt_pi, self.opt_alpha):
            opt.step()
        for p in (*self.q.parameters(), *self.er.parameters()):
            p.requires_grad_(True)
        with torch.no_grad():
            torch._foreach_lerp_(list(self.q_target.parameters()), list(self.q.parameters()), 0.005)
            torch._foreach_lerp_(list(self.er_target.parameters()), list(self.er.parameters()), 0.005)


def batched_rate(k: int, updates: int, threads: int) -> float:
    """Agent-updates/s of the prototype, each update drawing its K batches from K replay buffers (one gather)."""
    torch.set_num_threads(threads)
    agents = BatchedAgents(k)
    width = 2 * OBS + ACT + 5
    buffers = torch.rand(k, 10_000, width)
    rows = torch.arange(k)[:, None]

    def step() -> None:
        batch = buffers[rows, torch.randint(0, 10_000, (k, B))]  # (K, B, width)
        o, a, rest = batch[..., :OBS], batch[..., OBS:OBS + ACT], batch[..., OBS + ACT:]
        agents.update(o * 2 - 1, a * 2 - 1, rest[..., 0] - 1, rest[..., 1:1 + OBS] * 2 - 1,
                      (rest[..., OBS + 1] < 0.05).float(), rest[..., OBS + 2] * 0.4, rest[..., OBS + 3] * 0.4,
                      rest[..., OBS + 4] * 0.1)

    for _ in range(10):
        step()
    start = time.perf_counter()
    for _ in range(updates):
        step()
    return k * updates / (time.perf_counter() - start)


def trainer_rate(updates: int, threads: int, barrier=None) -> float:
    from mjrisk.learn.trainer import Trainer

    config = TrainConfig.load(resolve_config("one_obstacle"), [f"threads={threads}", "epochs=1"])
    with tempfile.TemporaryDirectory() as tmp:
        trainer = Trainer(config, Path(tmp) / "run", quiet=True)
        trainer._collect(1000)
        trainer._update(20)
        if barrier is not None:
            barrier.wait()  # the pool's processes time the same stretch
        start = time.perf_counter()
        trainer._update(updates)
        return updates / (time.perf_counter() - start)


def pool_rate(updates: int, processes: int) -> float:
    ctx = mp.get_context("spawn")
    with ctx.Manager() as manager, ctx.Pool(processes) as workers:
        barrier = manager.Barrier(processes)
        return sum(workers.starmap(trainer_rate, [(updates, 1, barrier)] * processes))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--updates", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=usable_cpus())
    parser.add_argument("--out", type=output_file, default=RESULTS)
    args = parser.parse_args()
    rates: dict[str, list[float]] = {"sequential": [], "batched 1": [], "batched 3": [], "pool": []}
    for _ in range(args.repeats):  # interleaved, so slow spells of a shared machine hit every row alike
        rates["sequential"].append(trainer_rate(args.updates, args.threads))
        rates["batched 1"].append(batched_rate(1, args.updates, args.threads))
        rates["batched 3"].append(batched_rate(3, args.updates // 3 + 1, args.threads))
        rates["pool"].append(pool_rate(args.updates, args.threads))
    med = {k: statistics.median(v) for k, v in rates.items()}
    ratio = med["batched 3"] / med["sequential"]
    result = {
        "command": f"python benchmarks/bench_seeds.py --updates {args.updates} --repeats {args.repeats} "
                   f"--threads {args.threads}",
        "threads": args.threads,
        "agent_updates_per_s": {k: {"median": round(v, 1), "repeats": [round(x, 1) for x in rates[k]]}
                                for k, v in med.items()},
        "batched3_over_sequential": round(ratio, 3),
        "pool_over_sequential": round(med["pool"] / med["sequential"], 3),
        "targets": {"k3_batched_vs_sequential": {"target": ">= 2", "measured": round(ratio, 3), "met": ratio >= 2}},
    }
    for k, v in med.items():
        print(f"{k:<12} {v:8.1f} agent-updates/s  {v / med['sequential']:.2f}x sequential")
    finish(result, args.out)


if __name__ == "__main__":
    main()
