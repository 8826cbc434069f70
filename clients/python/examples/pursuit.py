#!/usr/bin/env python3
"""A pursuit-evasion training loop in plain numpy, asking motioncost every
step: in each of `--envs` arenas a runner flees `--pursuers` soldiers.

Each step the runner's policy looks at `--candidates` spots around it and
heads for the one its pursuers reach last, by their motion-capture
running times (`path_cost_stream`: one open stream, one batch of
envs x pursuers x candidates queries per step; a spot a pursuer cannot
reach within its map counts as never). The pursuers head straight for the
runner. A runner caught (within 1 m) starts again elsewhere. Prints
steps/s (arena steps: one call answers every arena).

    python3 clients/python/examples/pursuit.py --server 127.0.0.1:50051
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import motioncost

ARENA_M = 30.0
CATCH_M = 1.0


class Pursuit:
    """`envs` arenas, each a runner and `pursuers` soldiers: positions and
    headings as arrays, stepped together."""

    def __init__(self, envs: int, pursuers: int, candidates: int, runner_speed: float, pursuer_speed: float, dt: float, seed: int):
        self.rng = np.random.default_rng(seed)
        self.envs, self.pursuers, self.dt = envs, pursuers, dt
        self.runner_speed, self.pursuer_speed = runner_speed, pursuer_speed
        angles = np.linspace(0, 2 * np.pi, candidates, endpoint=False)
        # Candidate spots: a ring 3 m around the runner.
        self.ring = 3.0 * np.column_stack([np.cos(angles), np.sin(angles)])
        self.runner = np.zeros((envs, 2))
        self.pursuer = np.zeros((envs, pursuers, 3))  # x, y, heading
        self.age = np.zeros(envs, dtype=int)
        self.reset(np.ones(envs, dtype=bool))

    def reset(self, which: np.ndarray) -> None:
        n = int(which.sum())
        self.runner[which] = self.rng.uniform(-ARENA_M / 4, ARENA_M / 4, (n, 2))
        offsets = self.rng.uniform(4.0, 7.0, (n, self.pursuers)) * np.exp(1j * self.rng.uniform(0, 2 * np.pi, (n, self.pursuers)))
        self.pursuer[which, :, 0] = self.runner[which, 0, None] + offsets.real
        self.pursuer[which, :, 1] = self.runner[which, 1, None] + offsets.imag
        to_runner = self.runner[which, None, :] - self.pursuer[which, :, :2]
        self.pursuer[which, :, 2] = np.arctan2(to_runner[..., 1], to_runner[..., 0])
        self.age[which] = 0

    def questions(self) -> tuple[np.ndarray, np.ndarray]:
        """Every pursuer's pose to every candidate spot of its arena:
        starts and targets of shape (envs * pursuers * candidates, ·)."""
        spots = np.clip(self.runner[:, None, :] + self.ring[None], -ARENA_M / 2, ARENA_M / 2)  # (E, C, 2)
        c = len(self.ring)
        starts = np.repeat(self.pursuer, c, axis=1).reshape(-1, 3)
        targets = np.repeat(spots[:, None], self.pursuers, axis=1).reshape(-1, 2)
        return starts, targets

    def step(self, seconds: np.ndarray, random: bool = False) -> int:
        """Moves everyone given the pursuers' seconds to each spot (or, with
        `random`, to a spot at random, for comparison); returns how many
        runners were caught."""
        c = len(self.ring)
        t = np.where(np.isnan(seconds), np.inf, seconds).reshape(self.envs, self.pursuers, c)
        first = t.min(axis=1)  # the soonest pursuer at each spot
        choice = self.rng.integers(c, size=self.envs) if random else first.argmax(axis=1)  # the spot they reach last
        spots = np.clip(self.runner + self.ring[choice], -ARENA_M / 2, ARENA_M / 2)
        heading = spots - self.runner
        self.runner += heading / np.linalg.norm(heading, axis=1, keepdims=True).clip(1e-9) * self.runner_speed * self.dt
        to_runner = self.runner[:, None, :] - self.pursuer[..., :2]
        self.pursuer[..., 2] = np.arctan2(to_runner[..., 1], to_runner[..., 0])
        step = self.pursuer_speed * self.dt
        self.pursuer[..., 0] += np.cos(self.pursuer[..., 2]) * step
        self.pursuer[..., 1] += np.sin(self.pursuer[..., 2]) * step
        self.age += 1
        caught = (np.linalg.norm(self.runner[:, None, :] - self.pursuer[..., :2], axis=2) < CATCH_M).any(axis=1)
        self.reset(caught)
        return int(caught.sum())


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--server", default="127.0.0.1:50051", help="host:port")
    p.add_argument("--token", default=None)
    p.add_argument("--model", default="soldier:run", help="the pursuers' model")
    p.add_argument("--envs", type=int, default=16)
    p.add_argument("--pursuers", type=int, default=3)
    p.add_argument("--candidates", type=int, default=8)
    p.add_argument("--steps", type=int, default=500)
    p.add_argument("--dt", type=float, default=0.2, help="seconds per step")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--random", action="store_true", help="runners pick spots at random (a baseline)")
    args = p.parse_args()

    env = Pursuit(args.envs, args.pursuers, args.candidates, runner_speed=3.2, pursuer_speed=3.0, dt=args.dt, seed=args.seed)
    caught, survived = 0, []
    with motioncost.Client(args.server, token=args.token) as client:
        with client.path_cost_stream(args.model) as pc:
            pc(*env.questions())  # the map into the server's cache
            began = time.perf_counter()
            for step in range(args.steps):
                ages = env.age.copy()
                n = env.step(pc(*env.questions()), random=args.random)
                if n:
                    caught += n
                    survived.extend(ages[env.age == 0].tolist())
            elapsed = time.perf_counter() - began
    queries = args.envs * args.pursuers * args.candidates
    print(f"{args.steps} steps of {args.envs} arenas ({queries} path costs a step) in {elapsed:.2f} s: "
          f"{args.steps / elapsed:,.0f} steps/s, {args.steps * args.envs / elapsed:,.0f} arena steps/s")
    mean = f"{np.mean(survived) * args.dt:.1f} s" if survived else "-"
    policy = "random spots" if args.random else "the spot pursuers reach last"
    print(f"runners heading for {policy}: {caught} caught, mean time to capture {mean}")


if __name__ == "__main__":
    main()
