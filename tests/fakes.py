"""A tiny scripted world for agent tests: no MuJoCo, exact and hand-checkable.

The robot sits at an integer position p in [0, length]. a0 moves +1, a1 moves -1 (a move past
either end collides and does not happen), a2/a3 are turns that change nothing the sensor sees.
The "scan" (metres) is [p, 0]. Reward -1 a step, -5 a collision, 0 on reaching ``goal``.
"""

import numpy as np

from soda_bench.protocol import Transition


class LineWorld:
    def __init__(self, length=20, goal=None, start=0, max_steps=10_000):
        self.length, self.goal, self.start, self.max_steps = length, goal, start, max_steps
        self.p = start
        self.steps = 0
        self.pose = (float(start), 0.0, 0.0)

    def scan(self):
        return np.array([float(self.p), 0.0])

    def reset(self, *, seed=None):
        self.p, self.steps = self.start, 0
        self.pose = (float(self.p), 0.0, 0.0)
        return self.scan()

    def step(self, a):
        self.steps += 1
        target = self.p + (1 if a == 0 else -1 if a == 1 else 0)
        collided = not 0 <= target <= self.length
        if not collided:
            self.p = target
        success = self.goal is not None and self.p == self.goal
        reward = 0.0 if success else (-5.0 if collided else -1.0)
        self.pose = (float(self.p), 0.0, 0.0)
        return Transition(
            self.scan(), reward, success, self.steps >= self.max_steps, collided, self.pose
        )
