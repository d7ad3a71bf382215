#!/usr/bin/env python3
"""The tutorial's SAC in PyTorch, faithfully (GaussianActor, TwinQCritic, SACAgent, ReplayBuffer,
train_sac), with Pendulum-v1's equations in NumPy instead of Gymnasium (not packaged in Debian).
It is the reference side of bench/compare; the tests never need it.

  sac_reference.py updates --state 3 --action 1 --hidden 256 --batch 256 --threads 1 --seconds 5
  sac_reference.py act --mode stochastic --seconds 3
  sac_reference.py train --steps 20000 --seed 0 [--sac-starts 777 --eval-episodes 100]
  sac_reference.py eval-checkpoint --checkpoint run/checkpoint.safetensors --episodes 100 --seed 777

Each prints one JSON line with its measurements.
"""
import argparse
import copy
import json
import resource
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from torch.distributions import Normal

LOG_STD_MIN = -20
LOG_STD_MAX = 2


class GaussianActor(nn.Module):
    def __init__(self, state_dim, action_dim, hidden_dim=256):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(state_dim, hidden_dim), nn.ReLU(),
                                 nn.Linear(hidden_dim, hidden_dim), nn.ReLU())
        self.mean_head = nn.Linear(hidden_dim, action_dim)
        self.log_std_head = nn.Linear(hidden_dim, action_dim)

    def forward(self, state):
        x = self.net(state)
        mean = self.mean_head(x)
        log_std = torch.clamp(self.log_std_head(x), LOG_STD_MIN, LOG_STD_MAX)
        return mean, log_std

    def sample(self, state):
        mean, log_std = self.forward(state)
        normal = Normal(mean, log_std.exp())
        z = normal.rsample()
        action = torch.tanh(z)
        log_prob = normal.log_prob(z) - torch.log(1 - action.pow(2) + 1e-6)
        return action, log_prob.sum(dim=-1, keepdim=True)

    def deterministic_action(self, state):
        mean, _ = self.forward(state)
        return torch.tanh(mean)


class TwinQCritic(nn.Module):
    def __init__(self, state_dim, action_dim, hidden_dim=256):
        super().__init__()

        def q():
            return nn.Sequential(nn.Linear(state_dim + action_dim, hidden_dim), nn.ReLU(),
                                 nn.Linear(hidden_dim, hidden_dim), nn.ReLU(), nn.Linear(hidden_dim, 1))
        self.q1, self.q2 = q(), q()

    def forward(self, state, action):
        x = torch.cat([state, action], dim=-1)
        return self.q1(x), self.q2(x)


class SACAgent:
    def __init__(self, state_dim, action_dim, hidden_dim=256, lr=3e-4, gamma=0.99, tau=0.005):
        self.gamma, self.tau = gamma, tau
        self.actor = GaussianActor(state_dim, action_dim, hidden_dim)
        self.critic = TwinQCritic(state_dim, action_dim, hidden_dim)
        self.critic_target = copy.deepcopy(self.critic)
        for p in self.critic_target.parameters():
            p.requires_grad = False
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=lr)
        self.target_entropy = -action_dim
        self.log_alpha = torch.zeros(1, requires_grad=True)
        self.alpha = self.log_alpha.exp().item()
        self.alpha_optimizer = torch.optim.Adam([self.log_alpha], lr=lr)

    def select_action(self, state, deterministic=False):
        state = torch.FloatTensor(state).unsqueeze(0)
        with torch.no_grad():
            action = self.actor.deterministic_action(state) if deterministic else self.actor.sample(state)[0]
        return action.squeeze(0).numpy()

    def update(self, batch):
        states, actions, rewards, next_states, dones = batch
        with torch.no_grad():
            next_actions, next_log_probs = self.actor.sample(next_states)
            q1_t, q2_t = self.critic_target(next_states, next_actions)
            target = rewards + self.gamma * (1 - dones) * (torch.min(q1_t, q2_t) - self.alpha * next_log_probs)
        q1, q2 = self.critic(states, actions)
        critic_loss = F.mse_loss(q1, target) + F.mse_loss(q2, target)
        self.critic_optimizer.zero_grad()
        critic_loss.backward()
        self.critic_optimizer.step()

        new_actions, log_probs = self.actor.sample(states)
        q1_new, q2_new = self.critic(states, new_actions)
        actor_loss = (self.alpha * log_probs - torch.min(q1_new, q2_new)).mean()
        self.actor_optimizer.zero_grad()
        actor_loss.backward()
        self.actor_optimizer.step()

        alpha_loss = -(self.log_alpha * (log_probs.detach() + self.target_entropy)).mean()
        self.alpha_optimizer.zero_grad()
        alpha_loss.backward()
        self.alpha_optimizer.step()
        self.alpha = self.log_alpha.exp().item()

        with torch.no_grad():
            for p, tp in zip(self.critic.parameters(), self.critic_target.parameters()):
                tp.data.copy_(self.tau * p.data + (1 - self.tau) * tp.data)
        return critic_loss.item(), actor_loss.item()


class ReplayBuffer:
    def __init__(self, state_dim, action_dim, capacity=1_000_000):
        self.capacity, self.idx, self.size = capacity, 0, 0
        self.states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.actions = np.zeros((capacity, action_dim), dtype=np.float32)
        self.rewards = np.zeros((capacity, 1), dtype=np.float32)
        self.next_states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.dones = np.zeros((capacity, 1), dtype=np.float32)

    def add(self, s, a, r, s2, d):
        self.states[self.idx], self.actions[self.idx], self.rewards[self.idx] = s, a, r
        self.next_states[self.idx], self.dones[self.idx] = s2, d
        self.idx = (self.idx + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)

    def sample(self, batch_size):
        i = np.random.randint(0, self.size, size=batch_size)
        return (torch.FloatTensor(self.states[i]), torch.FloatTensor(self.actions[i]), torch.FloatTensor(self.rewards[i]),
                torch.FloatTensor(self.next_states[i]), torch.FloatTensor(self.dones[i]))


class Pendulum:
    """Gymnasium's Pendulum-v1 (classic_control/pendulum.py) in NumPy, with its 200-step limit."""
    max_speed, max_torque, dt, g, m, l = 8.0, 2.0, 0.05, 10.0, 1.0, 1.0

    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def reset(self):
        self.th, self.thdot = self.rng.uniform(low=[-np.pi, -1.0], high=[np.pi, 1.0])
        self.t = 0
        return self._obs()

    def reset_to(self, th, thdot):
        self.th, self.thdot, self.t = th, thdot, 0
        return self._obs()

    def _obs(self):
        return np.array([np.cos(self.th), np.sin(self.th), self.thdot], dtype=np.float32)

    def step(self, u):
        u = np.clip(u, -self.max_torque, self.max_torque)[0]
        th_n = ((self.th + np.pi) % (2 * np.pi)) - np.pi
        costs = th_n ** 2 + 0.1 * self.thdot ** 2 + 0.001 * (u ** 2)
        newthdot = self.thdot + (3 * self.g / (2 * self.l) * np.sin(self.th) + 3.0 / (self.m * self.l ** 2) * u) * self.dt
        newthdot = np.clip(newthdot, -self.max_speed, self.max_speed)
        self.th, self.thdot = self.th + newthdot * self.dt, newthdot
        self.t += 1
        return self._obs(), -costs, False, self.t >= 200


MASK64 = (1 << 64) - 1


class SacRng:
    """sac's own generator (modules/core/rng.cppm): xoshiro256++ seeded through splitmix64, stream
    k k jumps of 2^128 draws on; uniform(low, high) = low + (high - low) u with u the top 53 bits
    (sac builds with -ffp-contract=off, so this double arithmetic is its arithmetic)."""
    JUMP = (0x180EC6D33CFD0ABA, 0xD5A61266F0C9392C, 0xA9582618E03FC9AA, 0x39ABDC4529B1661C)

    def __init__(self, seed, stream=0):
        self.s, sm = [], seed
        for _ in range(4):
            sm = (sm + 0x9E3779B97F4A7C15) & MASK64
            z = ((sm ^ (sm >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
            z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
            self.s.append(z ^ (z >> 31))
        for _ in range(stream):
            self.jump()

    @staticmethod
    def _rotl(x, k):
        return ((x << k) | (x >> (64 - k))) & MASK64

    def next_u64(self):
        s = self.s
        result = (self._rotl((s[0] + s[3]) & MASK64, 23) + s[0]) & MASK64
        t = (s[1] << 17) & MASK64
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = self._rotl(s[3], 45)
        return result

    def jump(self):
        acc = [0, 0, 0, 0]
        for word in self.JUMP:
            for b in range(64):
                if (word >> b) & 1:
                    acc = [a ^ x for a, x in zip(acc, self.s)]
                self.next_u64()
        self.s = acc

    def uniform(self, low, high):
        return low + (high - low) * (float(self.next_u64() >> 11) * 2.0 ** -53)


def sac_eval_starts(seed, episodes):
    """The Pendulum starts (th, thdot) of `sac eval --seed SEED` (examples/sac/runs.hpp, envs/
    pendulum.cppm): episode k resets with the k-th draw of Rng(seed, stream 3) as the seed of an
    Rng that gives th ~ U(-pi, pi), then thdot ~ U(-1, 1)."""
    seeds, starts = SacRng(seed, 3), []
    for _ in range(episodes):
        r = SacRng(seeds.next_u64())
        th = r.uniform(-np.pi, np.pi)
        starts.append((th, r.uniform(-1.0, 1.0)))
    return starts


def evaluate(agent, seed, episodes=10, starts=None):
    """Mean and std of the deterministic return over `episodes` episodes: from the starts of
    Pendulum(seed), or from `starts` (a list of (th, thdot)) when given."""
    env, returns = Pendulum(seed), []
    for k in range(episodes):
        s, ret, done = (env.reset() if starts is None else env.reset_to(*starts[k])), 0.0, False
        while not done:
            s, r, term, trunc = env.step(agent.select_action(s, deterministic=True) * 2.0)
            ret += r
            done = term or trunc
        returns.append(ret)
    return float(np.mean(returns)), float(np.std(returns))


def cmd_updates(a):
    agent = SACAgent(a.state, a.action, a.hidden)
    buf = ReplayBuffer(a.state, a.action, capacity=10000)
    for _ in range(10000):
        s = np.random.randn(a.state).astype(np.float32)
        buf.add(s, np.random.uniform(-1, 1, a.action), np.random.randn(), s, 0.0)
    for _ in range(5):
        agent.update(buf.sample(a.batch))
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < a.seconds:
        agent.update(buf.sample(a.batch))
        n += 1
    return {"updates_per_s": n / (time.perf_counter() - start), "updates": n}


def cmd_act(a):
    agent = SACAgent(3, 1, 256)
    s = np.array([0.1, -0.9, 0.3], dtype=np.float32)
    det = a.mode == "deterministic"
    for _ in range(100):
        agent.select_action(s, det)
    n, start = 0, time.perf_counter()
    while time.perf_counter() - start < a.seconds:
        agent.select_action(s, det)
        n += 1
    return {"act_us": 1e6 * (time.perf_counter() - start) / n}


def cmd_train(a):
    np.random.seed(a.seed)
    torch.manual_seed(a.seed)
    env = Pendulum(a.seed)
    agent, buf = SACAgent(3, 1, a.hidden, lr=a.lr, tau=a.tau), ReplayBuffer(3, 1)
    start = time.perf_counter()
    state, episode_return, returns = env.reset(), 0.0, []
    for step in range(a.steps):
        action = np.random.uniform(-2.0, 2.0, 1).astype(np.float32) if step < a.start_steps else agent.select_action(state) * 2.0
        next_state, reward, terminated, truncated = env.step(action)
        buf.add(state, action / 2.0, reward, next_state, float(terminated))
        state, episode_return = next_state, episode_return + reward
        if terminated or truncated:
            returns.append(episode_return)
            state, episode_return = env.reset(), 0.0
        if step >= a.start_steps and buf.size >= a.batch:
            agent.update(buf.sample(a.batch))
    wall = time.perf_counter() - start
    mean, std = evaluate(agent, a.seed + 1000)  # 10 episodes, as sac train's final evaluation
    out = {"wall_s": wall, "final_return": mean, "final_std": std, "last10_train_return": float(np.mean(returns[-10:]))}
    if a.sac_starts is not None:
        # The starts of `sac eval --seed SAC_STARTS`, so that both implementations' policies are
        # scored on the same states; timed apart, so that a caller timing the whole process can
        # take this extra evaluation back out.
        extra_start = time.perf_counter()
        starts = sac_eval_starts(a.sac_starts, a.eval_episodes)
        out["sac_starts_return"], out["sac_starts_std"] = evaluate(agent, 0, a.eval_episodes, starts)
        out.update({"sac_starts_seed": a.sac_starts, "sac_starts_episodes": a.eval_episodes,
                    "extra_eval_s": time.perf_counter() - extra_start})
    out["max_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return out


def read_safetensors(path):
    """The F32 tensors and the metadata of a safetensors file: an 8-byte little-endian header
    size, a JSON header (name -> dtype, shape, data_offsets), then the data."""
    with open(path, "rb") as f:
        blob = f.read()
    try:
        n = int.from_bytes(blob[:8], "little")
        header, data = json.loads(blob[8:8 + n]), blob[8 + n:]
        tensors = {name: np.frombuffer(data[t["data_offsets"][0]:t["data_offsets"][1]], dtype="<f4").reshape(t["shape"])
                   for name, t in header.items() if name != "__metadata__" and t["dtype"] == "F32"}
    except (ValueError, KeyError, TypeError) as e:  # a bad header, or data shorter than its offsets
        raise SystemExit(f"{path}: not a readable safetensors file ({e})")
    return tensors, header.get("__metadata__", {})


class CheckpointPolicy:
    """A sac checkpoint's policy (policy.l0 .. l2, [out, in]; the head's rows [0, A) the mean and
    [A, 2A) the log-std) in this file's GaussianActor, for its deterministic action tanh(mean)."""

    def __init__(self, path):
        tensors, meta = read_safetensors(path)
        try:
            s, a, hidden = int(meta["state_size"]), int(meta["action_size"]), [int(h) for h in meta["hidden"].split(",")]
        except (KeyError, ValueError, AttributeError) as e:  # a safetensors file that `sac train` did not write
            raise SystemExit(f"eval-checkpoint: {path} is not a sac checkpoint (its metadata lacks or garbles {e})")
        if meta.get("agent", "sac") != "sac":  # format version 2 names the agent; version 1 held SAC's only
            raise SystemExit(f"eval-checkpoint: {path} holds a {meta['agent']} agent, not a SAC policy")
        missing = [n for n in ("policy.l0.weight", "policy.l0.bias", "policy.l1.weight", "policy.l1.bias",
                               "policy.l2.weight", "policy.l2.bias") if n not in tensors]
        if missing:
            raise SystemExit(f"eval-checkpoint: {path} has no policy tensors {', '.join(missing)}")
        if (s, a) != (3, 1):
            raise SystemExit(f"eval-checkpoint: {path} holds a policy for {s} observations and {a} actions, not Pendulum's 3 and 1")
        if len(hidden) != 2 or hidden[0] != hidden[1]:
            raise SystemExit(f"eval-checkpoint: hidden ({meta['hidden']}) is not the tutorial's two equal layers")
        self.actor = GaussianActor(s, a, hidden[0])
        t = {k: torch.from_numpy(v.copy()) for k, v in tensors.items()}
        with torch.no_grad():
            for layer, name in ((self.actor.net[0], "policy.l0"), (self.actor.net[2], "policy.l1")):
                layer.weight.copy_(t[name + ".weight"])
                layer.bias.copy_(t[name + ".bias"])
            self.actor.mean_head.weight.copy_(t["policy.l2.weight"][:a])
            self.actor.mean_head.bias.copy_(t["policy.l2.bias"][:a])
            self.actor.log_std_head.weight.copy_(t["policy.l2.weight"][a:])
            self.actor.log_std_head.bias.copy_(t["policy.l2.bias"][a:])

    def select_action(self, state, deterministic=True):
        with torch.no_grad():
            return self.actor.deterministic_action(torch.as_tensor(state).unsqueeze(0))[0].numpy()


def cmd_eval_checkpoint(a):
    mean, std = evaluate(CheckpointPolicy(a.checkpoint), 0, a.episodes, sac_eval_starts(a.seed, a.episodes))
    return {"mean_return": mean, "std_return": std, "episodes": a.episodes, "seed": a.seed}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--threads", type=int, default=1)
    sub = p.add_subparsers(dest="cmd", required=True)
    u = sub.add_parser("updates")
    u.add_argument("--state", type=int, default=3)
    u.add_argument("--action", type=int, default=1)
    u.add_argument("--hidden", type=int, default=256)
    u.add_argument("--batch", type=int, default=256)
    u.add_argument("--seconds", type=float, default=5.0)
    c = sub.add_parser("act")
    c.add_argument("--mode", choices=["stochastic", "deterministic"], default="stochastic")
    c.add_argument("--seconds", type=float, default=3.0)
    t = sub.add_parser("train")
    t.add_argument("--steps", type=int, default=20000)
    t.add_argument("--start-steps", type=int, default=5000)
    t.add_argument("--hidden", type=int, default=256)
    t.add_argument("--batch", type=int, default=256)
    t.add_argument("--lr", type=float, default=3e-4)
    t.add_argument("--tau", type=float, default=0.005)
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--sac-starts", type=int, help="also evaluate the final policy on the starts of `sac eval --seed SAC_STARTS`")
    t.add_argument("--eval-episodes", type=int, default=100, help="episodes of that evaluation")
    e = sub.add_parser("eval-checkpoint", help="evaluate a sac checkpoint's Pendulum policy on the starts of `sac eval`")
    e.add_argument("--checkpoint", required=True)
    e.add_argument("--episodes", type=int, default=100)
    e.add_argument("--seed", type=int, default=777)
    a = p.parse_args()
    torch.set_num_threads(a.threads)
    out = {"updates": cmd_updates, "act": cmd_act, "train": cmd_train, "eval-checkpoint": cmd_eval_checkpoint}[a.cmd](a)
    out.update({"impl": "pytorch", "cmd": a.cmd, "threads": a.threads, "torch": torch.__version__})
    print(json.dumps(out))


if __name__ == "__main__":
    main()
