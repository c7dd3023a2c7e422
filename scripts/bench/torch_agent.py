#!/usr/bin/env python3
"""The PyTorch peer of `brainsad bench agent` (not part of CI).

Runs brainsad's default online-step and offline-update shapes in PyTorch on one CPU thread:
K = 5 ensemble members of 2 x 256 MLPs, N_c = 32 candidates, L = 5 imagination steps, N_q = 2
critics, batch 64, a 29-dim state; the online step once the M-step trains (the E-step's reward
and cost critics over the current state and `online_batch` = 16 buffer states, N_c candidates
each, and eq (11)'s step over those 17 states), as `brainsad bench agent` measures it; and a
plain 1024^3 matmul. `brainsad bench agent` runs this script itself right after its own
measurements when the venv below exists, so both sides are timed in one run. It installs torch with pip into brainsad's cache
by itself (once; the PyPI wheel is large) and writes its figures to
<cache>/bench-torch.json, which `brainsad bench agent` prints next to its own.
Usage: python3 scripts/bench/torch_agent.py [--reps 30]
"""
import json
import os
import subprocess
import sys
import time

TORCH = "torch"


def cache_dir():
    return os.environ.get("BRAINSAD_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "brainsad")


def ensure_venv():
    venv = os.path.join(cache_dir(), "bench-torch")
    py = os.path.join(venv, "bin", "python3")
    if not os.path.exists(os.path.join(venv, ".ok")):
        print(f"installing {TORCH} into {venv} (once)", file=sys.stderr)
        subprocess.check_call([sys.executable, "-m", "venv", venv])
        subprocess.check_call([os.path.join(venv, "bin", "pip"), "install", "--quiet",
                               "--disable-pip-version-check", TORCH])
        open(os.path.join(venv, ".ok"), "w").close()
    if os.path.realpath(sys.prefix) != os.path.realpath(venv):
        os.execv(py, [py] + sys.argv)


def main():
    ensure_venv()
    import torch
    from torch import nn

    torch.set_num_threads(1)
    reps = int(sys.argv[sys.argv.index("--reps") + 1]) if "--reps" in sys.argv else 30
    K, H, L, NC, NQ, S, A, B, M = 5, 256, 5, 32, 2, 29, 2, 64, 16

    def median(f):
        f()
        ts = []
        for _ in range(reps):
            t = time.perf_counter()
            f()
            ts.append(time.perf_counter() - t)
        ts.sort()
        return ts[len(ts) // 2] * 1e3

    class Ensemble(nn.Module):
        """M MLPs as batched matmuls, like brainsad's EnsembleMlp."""

        def __init__(self, m, sizes):
            super().__init__()
            self.w = nn.ParameterList([nn.Parameter(torch.randn(m, i, o) / i ** 0.5) for i, o in zip(sizes, sizes[1:])])
            self.b = nn.ParameterList([nn.Parameter(torch.zeros(m, 1, o)) for o in sizes[1:]])

        def forward(self, x):
            for i, (w, b) in enumerate(zip(self.w, self.b)):
                x = torch.baddbmm(b, x, w)
                if i + 1 < len(self.w):
                    x = torch.relu(x)
            return x

    model = Ensemble(K, [S + A, H, H, 2 * S + 1])
    actor = Ensemble(1, [S, H, H, 2 * A])
    actor_old = Ensemble(1, [S, H, H, 2 * A])
    critics = [Ensemble(NQ, [S + A, H, H, 1]) for _ in range(3)]
    targets = [Ensemble(NQ, [S + A, H, H, 1]) for _ in range(3)]
    short = Ensemble(1, [S, H, H, A])
    opt_actor = torch.optim.AdamW(actor.parameters(), lr=1e-4, weight_decay=0)
    opt_rest = torch.optim.AdamW([p for m in [model] + critics for p in m.parameters()], lr=3e-4, weight_decay=0)
    opt_short = torch.optim.AdamW(short.parameters(), lr=3e-4, weight_decay=0)

    a = torch.randn(1024, 1024)
    b = torch.randn(1024, 1024)
    matmul_ms = median(lambda: (a @ b).sum().item())

    s = torch.rand(1, S) * 2 - 1

    def policy(x):
        out = actor(x.unsqueeze(0)).squeeze(0)
        return out[:, :A], out[:, A:].clamp(-1.5, 1.0)

    def imagine(cands):
        with torch.no_grad():
            z = s.expand(K, NC, S).clone()
            act = cands.expand(K, NC, A)
            p_sum = torch.zeros(K, NC)
            sig_sum = torch.zeros(K, NC)
            for step in range(L):
                out = model(torch.cat([z, act], -1))
                sigma = torch.exp(-5 + 7 * torch.sigmoid(out[..., S:2 * S]))
                p_sum += torch.sigmoid(out[..., 2 * S])
                sig_sum += sigma.mean(-1)
                z = z + out[..., :S] + sigma * torch.randn_like(sigma)
                if step + 1 < L:
                    mu, ls = policy(z.reshape(K * NC, S))
                    act = torch.tanh(mu + ls.exp() * torch.randn_like(mu)).reshape(K, NC, A)
            return p_sum.sum(0), sig_sum.sum(0)

    cands = torch.rand(NC, A) * 1.8 - 0.9
    imagination_ms = median(lambda: imagine(cands))

    def q(net, x, act):
        inp = torch.cat([x, act], -1).expand(NQ, x.shape[0], S + A)
        return net(inp).squeeze(-1)

    recent = torch.rand(M, S) * 2 - 1

    def online():
        with torch.no_grad():
            mu, ls = policy(s)
            c = torch.tanh(mu + ls.exp() * torch.randn(NC, A))
        imagine(c)
        # The E-step: N_c fresh candidates at each of the M buffer states, the reward and cost
        # critics over all (1 + M) N_c of them, per-state softmax weights.
        states = torch.cat([s, recent])
        with torch.no_grad():
            mu_r, ls_r = policy(recent)
            c_r = torch.tanh(mu_r.repeat_interleave(NC, 0) + ls_r.exp().repeat_interleave(NC, 0)
                             * torch.randn(M * NC, A))
            cands = torch.cat([c, c_r])
            s_rep = states.repeat_interleave(NC, 0)
            qr = q(critics[0], s_rep, cands).mean(0)
            qc = q(critics[1], s_rep, cands).mean(0)
            w = torch.softmax((qr - 0.1 * qc).reshape(M + 1, NC), -1).reshape(-1)
        # The M-step over the 1 + M states.
        mu_b, ls_b = policy(states)
        u = torch.atanh(cands.clamp(-0.999, 0.999))
        mu_rep, ls_rep = mu_b.repeat_interleave(NC, 0), ls_b.repeat_interleave(NC, 0)
        logp = (-0.5 * ((u - mu_rep) / ls_rep.exp()) ** 2 - ls_rep).sum(-1)
        with torch.no_grad():
            out = actor_old(states.unsqueeze(0)).squeeze(0)
            mu_o, ls_o = out[:, :A], out[:, A:].clamp(-1.5, 1.0)
        kl = (ls_o - ls_b + (torch.exp(2 * ls_b) + (mu_b - mu_o) ** 2) / (2 * torch.exp(2 * ls_o)) - 0.5).sum(-1).mean()
        loss = -(w * logp).sum() / (M + 1) + 10 * kl
        opt_actor.zero_grad()
        loss.backward()
        opt_actor.step()
        with torch.no_grad():
            for po, pa in zip(actor_old.parameters(), actor.parameters()):
                po.mul_(0.995).add_(0.005 * pa)
            # The executed action, from the updated policy.
            mu, ls = policy(s)
            torch.tanh(mu + ls.exp() * torch.randn_like(mu))

    online_ms = median(online)

    xs, xa, xs2 = torch.rand(B, S), torch.rand(B, A), torch.rand(B, S)
    r, done = torch.rand(B), torch.zeros(B)

    def offline():
        out = model(torch.cat([xs, xa], -1).expand(K, B, S + A))
        log_std = -5 + 7 * torch.sigmoid(out[..., S:2 * S])
        nll = (0.5 * ((xs2 - xs - out[..., :S]) / log_std.exp()) ** 2 + log_std).mean()
        bce = nn.functional.binary_cross_entropy_with_logits(out[..., 2 * S], torch.zeros(K, B))
        total = nll + bce
        with torch.no_grad():
            mu, ls = policy(xs2)
            a2 = torch.tanh(mu + ls.exp() * torch.randn_like(mu))
        for c, t in zip(critics, targets):
            with torch.no_grad():
                y = r + 0.99 * (1 - done) * q(t, xs2, a2).mean(0)
            total = total + ((q(c, xs, xa) - y) ** 2).mean()
        opt_rest.zero_grad()
        total.backward()
        opt_rest.step()
        a_hat = torch.tanh(short(xs.unsqueeze(0)).squeeze(0))
        la = -0.5 * q(critics[2], xs, a_hat).mean() + 0.5 * ((a_hat - xa) ** 2).sum(-1).mean()
        opt_short.zero_grad()
        la.backward()
        opt_short.step()
        with torch.no_grad():
            for c, t in zip(critics, targets):
                for pt, pc in zip(t.parameters(), c.parameters()):
                    pt.mul_(0.995).add_(0.005 * pc)

    offline_ms = median(offline)
    result = {"torch": torch.__version__, "threads": 1, "matmul_ms": matmul_ms, "imagination_ms": imagination_ms,
              "online_ms": online_ms, "offline_ms": offline_ms}
    out = os.path.join(cache_dir(), "bench-torch.json")
    os.makedirs(cache_dir(), exist_ok=True)
    with open(out, "w") as f:
        json.dump(result, f, indent=1)
    print(json.dumps(result))
    print(f"written to {out}")


if __name__ == "__main__":
    main()
