"""A plain, readable Equilibrium-GNG: the reference the fast version must match step for step.

Same semantics as soda_bench.agents.gng (see its docstring); lists and a dict of edges, exact
distances, no caching.
"""

import numpy as np


class ReferenceGNG:
    def __init__(self, config, initial):
        self.cfg = config
        self.W = [np.array(w, dtype=np.float64) for w in initial]
        self.E = [0.0 for _ in self.W]
        self.edges = {}  # (i, j) with i < j -> age
        self.t = 0

    @staticmethod
    def key(i, j):
        return (i, j) if i < j else (j, i)

    def neighbours(self, i):
        return sorted(b if a == i else a for (a, b) in self.edges if i in (a, b))

    def step(self, x):
        cfg = self.cfg
        dist = [float(np.sum((x - w) ** 2)) for w in self.W]
        order = sorted(range(len(self.W)), key=lambda i: (dist[i], i))
        q1, q2 = order[0], order[1]
        for k in self.edges:  # age q1's edges, then (re)connect q1-q2 at age 0
            if q1 in k:
                self.edges[k] += 1
        self.edges[self.key(q1, q2)] = 0
        self.E[q1] += dist[q1]
        self.W[q1] = self.W[q1] + cfg.eps_b * (x - self.W[q1])
        for n in self.neighbours(q1):
            self.W[n] = self.W[n] + cfg.eps_n * (x - self.W[n])
        self.edges = {k: a for k, a in self.edges.items() if a <= cfg.age_max}
        for i in reversed(range(len(self.W))):
            if not self.neighbours(i):
                self.remove(i)
        self.t += 1
        if self.t % cfg.lam == 0 and np.mean(self.E) > cfg.error_threshold:
            self.insert()
        self.E = [e * (1.0 - cfg.beta) for e in self.E]

    def remove(self, i):
        del self.W[i]
        del self.E[i]
        shift = lambda j: j - 1 if j > i else j
        self.edges = {(shift(a), shift(b)): age for (a, b), age in self.edges.items()}

    def insert(self):
        cfg = self.cfg
        q = max(range(len(self.E)), key=lambda i: (self.E[i], -i))
        f = max(self.neighbours(q), key=lambda i: (self.E[i], -i))
        r = len(self.W)
        self.W.append(0.5 * (self.W[q] + self.W[f]))
        del self.edges[self.key(q, f)]
        self.edges[self.key(q, r)] = 0
        self.edges[self.key(f, r)] = 0
        self.E[q] *= 1.0 - cfg.alpha
        self.E[f] *= 1.0 - cfg.alpha
        self.E.append(self.E[q])
