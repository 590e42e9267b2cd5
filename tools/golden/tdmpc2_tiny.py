#!/usr/bin/python3
"""Writes tests/data/tdmpc2_tiny.json: double-precision reference values of one
complete TD-MPC2 update (docs/recipes.md; the TD-MPC2 recipe as its official code runs
it), on the tiny sizes of tests/data/bmpc_tiny.json, with explicit parameters, injected
noise and injected member pairs.

It is an implementation of its own, written from the recipe's definition, with a small
reverse-mode automatic differentiation over NumPy float64 (no hand-written gradient),
and it checks itself before writing: every gradient it reports is compared with central
finite differences, and the scaled entropy's gradient identity (A on every log σ, 0 on
μ_raw) is verified.

    /usr/bin/python3 tools/golden/tdmpc2_tiny.py tests/data/tdmpc2_tiny.json

Uses Debian's python3-numpy.
"""

import json
import math
import sys

import numpy as np

# ----------------------------------------------------------------------------- autodiff


class Var:
    """A float64 array with reverse-mode gradients."""

    def __init__(self, value, parents=(), backward=None):
        self.value = np.asarray(value, dtype=np.float64)
        self.parents = parents
        self.backward_fn = backward
        self.grad = None

    # arithmetic -----------------------------------------------------------------
    def __add__(self, other):
        other = lift(other)
        return Var(self.value + other.value, (self, other),
                   lambda g: (unbroadcast(g, self.value.shape), unbroadcast(g, other.value.shape)))

    __radd__ = __add__

    def __sub__(self, other):
        other = lift(other)
        return Var(self.value - other.value, (self, other),
                   lambda g: (unbroadcast(g, self.value.shape), unbroadcast(-g, other.value.shape)))

    def __rsub__(self, other):
        return lift(other) - self

    def __mul__(self, other):
        other = lift(other)
        return Var(self.value * other.value, (self, other),
                   lambda g: (unbroadcast(g * other.value, self.value.shape),
                              unbroadcast(g * self.value, other.value.shape)))

    __rmul__ = __mul__

    def __truediv__(self, other):
        other = lift(other)
        return Var(self.value / other.value, (self, other),
                   lambda g: (unbroadcast(g / other.value, self.value.shape),
                              unbroadcast(-g * self.value / other.value ** 2, other.value.shape)))

    def __rtruediv__(self, other):
        return lift(other) / self

    def __neg__(self):
        return Var(-self.value, (self,), lambda g: (-g,))

    def __matmul__(self, other):
        return Var(self.value @ other.value, (self, other),
                   lambda g: (unbroadcast(g @ np.swapaxes(other.value, -1, -2), self.value.shape),
                              unbroadcast(np.swapaxes(self.value, -1, -2) @ g, other.value.shape)))

    @property
    def T(self):
        return Var(self.value.T, (self,), lambda g: (g.T,))

    def __getitem__(self, index):
        def back(g):
            out = np.zeros_like(self.value)
            np.add.at(out, index, g)
            return (out,)
        return Var(self.value[index], (self,), back)

    def sum(self, axis=None, keepdims=False):
        def back(g):
            if axis is not None and not keepdims:
                g = np.expand_dims(g, axis)
            return (np.broadcast_to(g, self.value.shape).copy(),)
        return Var(self.value.sum(axis=axis, keepdims=keepdims), (self,), back)

    def mean(self, axis=None, keepdims=False):
        n = self.value.size if axis is None else self.value.shape[axis]
        return self.sum(axis, keepdims) / float(n)

    def reshape(self, *shape):
        return Var(self.value.reshape(*shape), (self,), lambda g: (g.reshape(self.value.shape),))

    # the backward pass ------------------------------------------------------------
    def backward(self, seed=None):
        order, seen = [], set()

        def visit(v):
            if id(v) in seen:
                return
            seen.add(id(v))
            for p in v.parents:
                visit(p)
            order.append(v)

        visit(self)
        for v in order:
            v.grad = None
        self.grad = np.ones_like(self.value) if seed is None else seed
        for v in reversed(order):
            if v.backward_fn is None or v.grad is None:
                continue
            for p, g in zip(v.parents, v.backward_fn(v.grad)):
                if g is None:
                    continue
                p.grad = g if p.grad is None else p.grad + g


def lift(x):
    return x if isinstance(x, Var) else Var(x)


def unbroadcast(g, shape):
    while g.ndim > len(shape):
        g = g.sum(axis=0)
    for i, n in enumerate(shape):
        if n == 1 and g.shape[i] != 1:
            g = g.sum(axis=i, keepdims=True)
    return g


def exp(x):
    y = np.exp(x.value)
    return Var(y, (x,), lambda g: (g * y,))


def log(x):
    return Var(np.log(x.value), (x,), lambda g: (g / x.value,))


def tanh(x):
    y = np.tanh(x.value)
    return Var(y, (x,), lambda g: (g * (1.0 - y * y),))


def sqrt(x):
    y = np.sqrt(x.value)
    return Var(y, (x,), lambda g: (g / (2.0 * y),))


def relu(x):
    # PyTorch's derivative at 0 is 0.
    return Var(np.maximum(x.value, 0.0), (x,), lambda g: (g * (x.value > 0.0),))


def concat(xs):
    sizes = [x.value.shape[-1] for x in xs]
    bounds = np.cumsum([0] + sizes)

    def back(g):
        return tuple(g[..., bounds[i]:bounds[i + 1]] for i in range(len(xs)))
    return Var(np.concatenate([x.value for x in xs], axis=-1), tuple(xs), back)


def symexp(x):
    y = np.sign(x.value) * (np.exp(np.abs(x.value)) - 1.0)
    return Var(y, (x,), lambda g: (g * np.exp(np.abs(x.value)),))


def softmax(x):
    shifted = x - Var(x.value.max(axis=-1, keepdims=True))  # the shift is a constant
    e = exp(shifted)
    return e / e.sum(axis=-1, keepdims=True)


def log_softmax(x):
    shifted = x - Var(x.value.max(axis=-1, keepdims=True))
    return shifted - log(exp(shifted).sum(axis=-1, keepdims=True))


def detach(x):
    return Var(x.value.copy())


# ----------------------------------------------------------------------------- the spec

OBS, ACT, LATENT, MLP, ENC = 5, 2, 16, 12, 10
NUM_Q, BINS, VMIN, VMAX = 5, 101, -10.0, 10.0
BIN = (VMAX - VMIN) / (BINS - 1)
H, B = 3, 4
GAMMA, RHO = 0.99, 0.5
LOG_STD_MIN, LOG_STD_MAX = -10.0, 2.0
ENTROPY_COEF = 1e-4
LOG_PROB_C = 0.9189385175704956
LR, ENC_LR_SCALE, BETAS = 3e-4, 0.3, (0.9, 0.999)
ADAM_EPS, PI_ADAM_EPS, CLIP = 1e-8, 1e-5, 20.0
TAU, SCALE_TAU = 0.01, 0.01
COEF = {"consistency": 20.0, "reward": 0.1, "value": 0.1}
LN_EPS = 1e-5
SUPPORT = VMIN + BIN * np.arange(BINS)

# Each net: its layers as (in, out, kind); kind "mish" (NormedLinear + Mish), "simnorm"
# (NormedLinear + SimNorm) or "linear" (a plain Linear).
NETS = {
    "encoder": [(OBS, ENC, "mish"), (ENC, LATENT, "simnorm")],
    "dynamics": [(LATENT + ACT, MLP, "mish"), (MLP, MLP, "mish"), (MLP, LATENT, "simnorm")],
    "reward": [(LATENT + ACT, MLP, "mish"), (MLP, MLP, "mish"), (MLP, BINS, "linear")],
    "policy": [(LATENT, MLP, "mish"), (MLP, MLP, "mish"), (MLP, 2 * ACT, "linear")],
}
Q_LAYERS = [(LATENT + ACT, MLP, "mish"), (MLP, MLP, "mish"), (MLP, BINS, "linear")]
for q in range(NUM_Q):
    NETS[f"value.q{q}"] = Q_LAYERS
MODEL_NETS = ["encoder", "dynamics", "reward"] + [f"value.q{q}" for q in range(NUM_Q)]


def tensor_names(net):
    names = []
    for i, (fan_in, fan_out, kind) in enumerate(NETS[net]):
        names.append((f"{net}.layer{i}.linear.weight", (fan_out, fan_in)))
        names.append((f"{net}.layer{i}.linear.bias", (fan_out,)))
        if kind != "linear":
            names.append((f"{net}.layer{i}.ln.weight", (fan_out,)))
            names.append((f"{net}.layer{i}.ln.bias", (fan_out,)))
    return names


def mish(x):
    return x * tanh(log(1.0 + exp(x)))


def layer_norm(x, gain, bias):
    mean = x.mean(axis=-1, keepdims=True)
    centred = x - mean
    var = (centred * centred).mean(axis=-1, keepdims=True)
    return centred / sqrt(var + LN_EPS) * gain + bias


def simnorm(x):
    shape = x.value.shape
    groups = x.reshape(*shape[:-1], shape[-1] // 8, 8)
    return softmax(groups).reshape(*shape)


def forward(params, net, x, prefix=None):
    prefix = prefix or net
    for i, (_, _, kind) in enumerate(NETS[net]):
        w, b = params[f"{prefix}.layer{i}.linear.weight"], params[f"{prefix}.layer{i}.linear.bias"]
        x = x @ w.T + b
        if kind == "linear":
            continue
        x = layer_norm(x, params[f"{prefix}.layer{i}.ln.weight"], params[f"{prefix}.layer{i}.ln.bias"])
        x = mish(x) if kind == "mish" else simnorm(x)
    return x


def decode(logits):
    return symexp((softmax(logits) * SUPPORT).sum(axis=-1, keepdims=True))


def two_hot(x):
    x = np.asarray(x, dtype=np.float64)
    s = np.clip(np.sign(x) * np.log1p(np.abs(x)), VMIN, VMAX)
    u = (s - VMIN) / BIN
    k = np.floor(u).astype(int)
    f = u - k
    out = np.zeros(x.shape[:-1] + (BINS,))
    flat = out.reshape(-1, BINS)
    for row, (kk, ff) in enumerate(zip(k.reshape(-1), f.reshape(-1))):
        flat[row, kk] += 1.0 - ff
        flat[row, (kk + 1) % BINS] += ff
    return out


def soft_ce(logits, target):
    return -(Var(two_hot(target)) * log_softmax(logits)).sum(axis=-1, keepdims=True)


def tdmpc2_head(out, eps):
    """TD-MPC2's policy head on outputs [..., 2A] with noise eps [..., A] (docs/recipes.md §3.2)."""
    mu_raw, s_raw = out[..., :ACT], out[..., ACT:]
    log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (tanh(s_raw) + 1.0)
    eps_v = Var(eps)
    log_prob_gauss = (-0.5 * eps_v * eps_v - log_std - LOG_PROB_C).sum(axis=-1, keepdims=True)
    u = mu_raw + exp(log_std) * eps_v
    action = tanh(u)
    log_prob = log_prob_gauss - log(relu(1.0 - action * action) + 1e-6).sum(axis=-1, keepdims=True)
    scaled_entropy = -log_prob * (ACT * log_prob_gauss) / (log_prob + 1e-8)
    return {"mean_raw": mu_raw, "log_std_raw": s_raw, "mean": tanh(mu_raw), "log_std": log_std, "std": exp(log_std),
            "u": u, "action": action, "log_prob_gauss": log_prob_gauss, "log_prob": log_prob,
            "entropy": -log_prob, "scaled_entropy": scaled_entropy}


def running_scale(values, before):
    s = np.sort(np.asarray(values, dtype=np.float64).reshape(-1))
    n = len(s)
    out = {"S_before": before, "sorted": s}
    for name, p in (("p5", 5.0), ("p95", 95.0)):
        pos = p * (n - 1) / 100.0
        lo = int(math.floor(pos))
        hi = min(lo + 1, n - 1)
        w = pos - lo
        out[name] = s[lo] * (1.0 - w) + s[hi] * w
    out["range"] = out["p95"] - out["p5"]
    out["floor_active"] = not (out["range"] > 1.0)
    out["clamped"] = 1.0 if out["floor_active"] else out["range"]
    out["S_after"] = before + SCALE_TAU * (out["clamped"] - before)
    return out


def adam_first_step(params, grads, lr, eps):
    m = (1.0 - BETAS[0]) * grads
    v = (1.0 - BETAS[1]) * grads * grads
    step = lr / (1.0 - BETAS[0])
    return params - step * m / (np.sqrt(v) / math.sqrt(1.0 - BETAS[1]) + eps), m, v


def clip_coefficient(norm, clip=CLIP):
    return min(1.0, clip / (norm + 1e-6))


CLIP_VARIANT = 0.25  # a clip norm below the policy's gradient norm, so that clipping acts


# ----------------------------------------------------------------------------- the update


def make_inputs(rng):
    params = {}
    for net in NETS:
        for name, shape in tensor_names(net):
            if ".ln.weight" in name:
                params[name] = 1.0 + 0.2 * rng.standard_normal(shape)
            elif ".ln.bias" in name:
                params[name] = 0.2 * rng.standard_normal(shape)
            elif net.startswith("value.") and ".layer2." in name:
                # Wide value heads: the Q values at t = 0 spread beyond the scale's floor of 1.
                params[name] = 1.5 * rng.standard_normal(shape)
            else:
                params[name] = 0.3 * rng.standard_normal(shape)
    for q in range(NUM_Q):
        for name, shape in tensor_names(f"value.q{q}"):
            params["target_" + name] = params[name] + 0.1 * rng.standard_normal(shape)
    batch = {
        "obs": rng.standard_normal((H + 1, B, OBS)),
        "action": np.clip(rng.uniform(-1.2, 1.2, (H, B, ACT)), -1.0, 1.0),  # exact ±1 included
        "reward": rng.standard_normal((H, B, 1)),
        "eps_td": rng.standard_normal((H, B, ACT)),
        "eps_pi": rng.standard_normal((H + 1, B, ACT)),
    }
    batch["reward"][0, 1, 0] = 0.0
    batch["reward"][2, 0, 0] = 5e4  # symlog beyond vmax: clamped
    return params, batch


def variables(params, names):
    return {k: Var(v) for k, v in params.items() if any(k.startswith(n + ".") for n in names)}


def model_loss(params, batch, td_targets, true_zs):
    """The model loss; `td_targets` and the consistency targets `true_zs` are constants."""
    p = variables(params, MODEL_NETS)
    zs = [forward(p, "encoder", Var(batch["obs"][0]))]
    value_logits, value_ce, reward_logits, reward_ce = [], [], [], []
    consistency_per_step, losses = [], {"consistency": Var(0.0), "reward": Var(0.0), "value": Var(0.0)}
    true_zs = [Var(z) for z in true_zs]
    for t in range(H):
        za = concat([zs[t], Var(batch["action"][t])])
        zs.append(forward(p, "dynamics", za))
        diff = zs[t + 1] - true_zs[t + 1]
        consistency = (diff * diff).mean()
        consistency_per_step.append(consistency)
        r_logits = forward(p, "reward", za)
        r_ce = soft_ce(r_logits, batch["reward"][t])
        reward_logits.append(r_logits)
        reward_ce.append(r_ce)
        w = RHO ** t
        losses["consistency"] = losses["consistency"] + w * consistency
        losses["reward"] = losses["reward"] + w * r_ce.mean()
        step_logits, step_ce = [], []
        for q in range(NUM_Q):
            v_logits = forward(p, f"value.q{q}", za)
            v_ce = soft_ce(v_logits, td_targets[t])
            step_logits.append(v_logits)
            step_ce.append(v_ce)
            losses["value"] = losses["value"] + w * v_ce.mean()
        value_logits.append(step_logits)
        value_ce.append(step_ce)
    losses["consistency"] = losses["consistency"] / float(H)
    losses["reward"] = losses["reward"] / float(H)
    losses["value"] = losses["value"] / float(H * NUM_Q)
    total = (COEF["consistency"] * losses["consistency"] + COEF["reward"] * losses["reward"]
             + COEF["value"] * losses["value"])
    return {"p": p, "zs": zs, "true_zs": true_zs, "consistency_per_step": consistency_per_step,
            "reward_logits": reward_logits, "reward_ce": reward_ce, "value_logits": value_logits,
            "value_ce": value_ce, "losses": losses, "total": total}


def policy_loss(params, q_params, zs, eps_pi, pair, scale_before, fixed_scale=None):
    """The max-Q policy loss; the running scale moves from the detached t = 0 Q values
    (a constant of the loss: `fixed_scale` holds it for finite differences)."""
    p = variables(params, ["policy"])
    qp = {k: Var(v) for k, v in q_params.items()}  # detached: constants of this loss
    heads, q_members, q_avg, per_step = [], [], [], []
    for t in range(H + 1):
        z = Var(zs[t])
        head = tdmpc2_head(forward(p, "policy", z), eps_pi[t])
        heads.append(head)
        za = concat([z, head["action"]])
        members = [decode(forward(qp, f"value.q{q}", za)) for q in range(NUM_Q)]
        q_members.append(members)
        q_avg.append(0.5 * (members[pair[0]] + members[pair[1]]))
    scale = running_scale(q_avg[0].value, scale_before)
    s_after = scale["S_after"] if fixed_scale is None else fixed_scale
    loss = Var(0.0)
    for t in range(H + 1):
        step = (-(ENTROPY_COEF * heads[t]["scaled_entropy"] + q_avg[t] / s_after)).mean()
        per_step.append(step)
        loss = loss + (RHO ** t) * step
    loss = loss / float(H + 1)
    return {"p": p, "heads": heads, "q_members": q_members, "q_avg": q_avg, "scale": scale, "per_step": per_step,
            "loss": loss}


# ----------------------------------------------------------------------------- self-checks


def check_gradients(loss_of, params, names, label, samples=12, seed=5):
    """Central differences on `samples` entries of every tensor of `names`."""
    rng = np.random.default_rng(seed)
    loss = loss_of(params)
    loss.backward()
    analytic = {k: v.grad for k, v in loss.parents_vars.items()}
    worst = 0.0
    for name in names:
        value = params[name]
        for _ in range(samples):
            idx = tuple(rng.integers(0, n) for n in value.shape)
            h = 1e-6 * max(1.0, abs(value[idx]))
            plus, minus = dict(params), dict(params)
            plus[name] = value.copy()
            minus[name] = value.copy()
            plus[name][idx] += h
            minus[name][idx] -= h
            numeric = (loss_of(plus).value - loss_of(minus).value) / (2 * h)
            exact = analytic[name][idx]
            err = abs(numeric - exact) / max(1e-7, abs(numeric) + abs(exact))
            worst = max(worst, err)
            if err > 1e-5 and abs(numeric - exact) > 1e-9:
                sys.exit(f"self-check failed: {label} {name}{idx}: autodiff {exact}, finite differences {numeric}")
    print(f"self-check: {label} gradients match central differences (worst relative error {worst:.1e})")


def check_entropy_identity(rng):
    """∂ scaled_entropy / ∂ log σ_i = A and ∂ / ∂ μ_raw = 0, to 1e-7 relative, by central
    differences, at random inputs whose corrected log-probability is at least 1 away from
    0 (the ratio is singular at 0, docs/recipes.md §6.3)."""
    trial = 0
    while trial < 20:
        mu_raw = rng.uniform(-1.0, 1.0, ACT)
        log_std = rng.uniform(-3.0, 0.0, ACT)
        eps = rng.standard_normal(ACT)

        def lpc_of(mu, ls):
            lpg = np.sum(-0.5 * eps * eps - ls - LOG_PROB_C)
            a = np.tanh(mu + np.exp(ls) * eps)
            return lpg, lpg - np.sum(np.log(np.maximum(1 - a * a, 0) + 1e-6))

        def se(mu, ls):
            lpg, lpc = lpc_of(mu, ls)
            return -lpc * (ACT * lpg) / (lpc + 1e-8)

        if abs(lpc_of(mu_raw, log_std)[1]) < 1.0:
            continue
        trial += 1

        for i in range(ACT):
            h = 1e-6
            d = np.zeros(ACT)
            d[i] = h
            d_ls = (se(mu_raw, log_std + d) - se(mu_raw, log_std - d)) / (2 * h)
            d_mu = (se(mu_raw + d, log_std) - se(mu_raw - d, log_std)) / (2 * h)
            if abs(d_ls - ACT) > 1e-7 * ACT or abs(d_mu) > 1e-6:
                sys.exit(f"self-check failed: entropy identity trial {trial}: d/dlogσ {d_ls}, d/dμ {d_mu}")
    print("self-check: the scaled entropy's gradient is A on every log σ and 0 on μ_raw")


# ----------------------------------------------------------------------------- output


def array(x):
    x = np.asarray(x.value if isinstance(x, Var) else x, dtype=np.float64)
    return {"shape": list(x.shape), "data": [float(v) for v in x.reshape(-1)]}


def stack(xs):
    return np.stack([x.value if isinstance(x, Var) else x for x in xs])


def main():
    out_path = sys.argv[1] if len(sys.argv) > 1 else "tests/data/tdmpc2_tiny.json"
    rng = np.random.default_rng(20251215)
    params, batch = make_inputs(rng)
    pair_td, pair_pi = [3, 1], [0, 4]

    # Saturate one entry of the policy step's sample (|u| = 25: tanh(u) = 1 exactly, so
    # max(1 - a², 0) + 1e-6 takes its flat side) by choosing its noise.
    pre = variables(params, ["policy", "encoder", "dynamics"])
    z0 = forward(pre, "encoder", Var(batch["obs"][0])).value
    head0 = tdmpc2_head(forward(pre, "policy", Var(z0)), batch["eps_pi"][0])
    batch["eps_pi"][0, 2, 1] = (25.0 - head0["mean_raw"].value[2, 1]) / head0["std"].value[2, 1]

    # Value target (no gradient): r_t + γ min of the pair of target members at
    # (ẑ_{t+1}, a′), a′ a TD-MPC2-head sample at ẑ_{t+1} with eps_td[t].
    everything = {k: Var(v) for k, v in params.items()}
    target = {k[len("target_"):]: Var(v) for k, v in params.items() if k.startswith("target_")}
    true_zs = [forward(everything, "encoder", Var(batch["obs"][t])).value for t in range(H + 1)]
    td = {"true_zs": stack(true_zs), "heads": [], "members": [], "min": [], "targets": []}
    for t in range(H):
        head = tdmpc2_head(forward(everything, "policy", Var(true_zs[t + 1])), batch["eps_td"][t])
        za = concat([Var(true_zs[t + 1]), Var(head["action"].value)])
        members = [decode(forward(target, f"value.q{q}", za)).value for q in range(NUM_Q)]
        low = np.minimum(members[pair_td[0]], members[pair_td[1]])
        td["heads"].append(head)
        td["members"].append(members)
        td["min"].append(low)
        td["targets"].append(batch["reward"][t] + GAMMA * low)

    # Model step.
    model = model_loss(params, batch, td["targets"], true_zs)
    model["total"].backward()
    grads = {k: v.grad for k, v in model["p"].items()}
    norm = math.sqrt(sum(float(np.sum(g * g)) for g in grads.values()))
    coef = clip_coefficient(norm)
    params_after = dict(params)
    for k, g in grads.items():
        lr = LR * ENC_LR_SCALE if k.startswith("encoder.") else LR
        params_after[k], _, _ = adam_first_step(params[k], g * coef, lr, ADAM_EPS)

    # Policy step on the pre-step rollout latents z_0..z_H, against the post-step Q.
    zs = [z.value for z in model["zs"]]
    q_params = {k: params_after[k] for k in params_after if k.startswith("value.")}
    pol = policy_loss(params, q_params, zs, batch["eps_pi"], pair_pi, 1.0)
    pol["loss"].backward()
    pi_grads = {k: v.grad for k, v in pol["p"].items()}
    pi_norm = math.sqrt(sum(float(np.sum(g * g)) for g in pi_grads.values()))
    pi_coef = clip_coefficient(pi_norm)
    pi_after, pi_moments, pi_variant_after = {}, {}, {}
    pi_variant_coef = clip_coefficient(pi_norm, CLIP_VARIANT)
    for k, g in pi_grads.items():
        pi_after[k], m, v = adam_first_step(params[k], g * pi_coef, LR, PI_ADAM_EPS)
        pi_moments[k] = (m, v)
        pi_variant_after[k], _, _ = adam_first_step(params[k], g * pi_variant_coef, LR, PI_ADAM_EPS)

    # Target update with the post-step value members.
    target_after = {}
    for q in range(NUM_Q):
        for name, _ in tensor_names(f"value.q{q}"):
            theta_bar = params["target_" + name]
            target_after["target_" + name] = theta_bar + TAU * (params_after[name] - theta_bar)

    # Self-checks: every reported gradient against central differences.
    def model_total(p):
        m = model_loss(p, batch, td["targets"], true_zs)
        m["total"].parents_vars = m["p"]
        return m["total"]

    def policy_total(p):
        r = policy_loss(p, q_params, zs, batch["eps_pi"], pair_pi, 1.0, pol["scale"]["S_after"])
        r["loss"].parents_vars = r["p"]
        return r["loss"]

    check_gradients(model_total, params, sorted(grads), "model loss")
    check_gradients(policy_total, params, sorted(pi_grads), "policy loss")
    check_entropy_identity(np.random.default_rng(3))
    if not np.any(np.abs(stack([h["u"] for h in pol["heads"]])) >= 20.0):
        sys.exit("self-check failed: no saturating entry")

    def heads_of(hs):
        keys = ["mean_raw", "log_std_raw", "mean", "log_std", "std", "u", "action", "log_prob_gauss", "log_prob",
                "entropy", "scaled_entropy"]
        return {k: array(stack([h[k] for h in hs])) for k in keys}

    layout = {name: {"shape": list(shape)} for net in NETS for name, shape in tensor_names(net)}
    golden = {
        "format": "tdmpc2_tiny 1",
        "description": __doc__.strip().split("\n\n")[0],
        "layout": "arrays {shape, data} in row-major order; activations [..., B, features]; sequences time-major; "
                  "ensembles member first; Linear weights [out, in]",
        "config": {"obs_dim": OBS, "action_dim": ACT, "latent_dim": LATENT, "mlp_dim": MLP, "enc_dim": ENC,
                   "num_q": NUM_Q, "num_bins": BINS, "vmin": VMIN, "vmax": VMAX, "horizon": H, "batch_size": B,
                   "discount": GAMMA, "rho": RHO, "log_std_min": LOG_STD_MIN, "log_std_max": LOG_STD_MAX,
                   "entropy_coef": ENTROPY_COEF, "lr": LR, "enc_lr_scale": ENC_LR_SCALE, "adam_eps": ADAM_EPS,
                   "pi_adam_eps": PI_ADAM_EPS, "grad_clip_norm": CLIP, "tau": TAU, "scale_tau": SCALE_TAU,
                   "dropout": 0.0, "consistency_coef": COEF["consistency"], "reward_coef": COEF["reward"],
                   "value_coef": COEF["value"], "pair_td": pair_td, "pair_pi": pair_pi,
                   "value_target": "min of pair_td of the target members", "policy_q": "average of pair_pi"},
        "parameter_names": layout,
        "params_init": {k: array(v) for k, v in params.items()},
        "batch": {k: array(v) for k, v in batch.items()},
        "td_target": {
            "true_zs": array(td["true_zs"]),
            "policy": heads_of(td["heads"]),
            "target_q_members": array(np.stack([np.stack(m) for m in td["members"]], axis=1)),  # [5, H, B, 1]
            "target_q_min": array(np.stack(td["min"])),
            "td_targets": array(np.stack(td["targets"])),
        },
        "model_update": {
            "zs": array(stack(model["zs"])),
            "consistency_per_step": array(np.array([c.value for c in model["consistency_per_step"]])),
            "reward_logits": array(stack(model["reward_logits"])),
            "reward_ce": array(stack(model["reward_ce"])[..., 0]),
            "value_logits": array(np.stack([stack(step) for step in model["value_logits"]], axis=1)),  # [5, H, B, 101]
            "value_ce": array(np.stack([stack(step)[..., 0] for step in model["value_ce"]], axis=1)),  # [5, H, B]
            "losses": {k: float(v.value) for k, v in model["losses"].items()} | {"total": float(model["total"].value)},
            "grads": {k: array(g) for k, g in grads.items()},
            "grad_norm": norm,
            "clip_coef": coef,
            "clip_active": coef < 1.0,
            "params_after": {k: array(params_after[k]) for k in grads},
        },
        "policy_update": {
            "zs": array(np.stack(zs)),
            "policy": heads_of(pol["heads"]),
            "q_members": array(np.stack([np.stack([m.value for m in step]) for step in pol["q_members"]], axis=1)),
            "q_avg": array(stack(pol["q_avg"])),
            "scale": {k: (array(v) if isinstance(v, np.ndarray) else (bool(v) if isinstance(v, (bool, np.bool_)) else float(v)))
                      for k, v in pol["scale"].items()},
            "per_step": array(np.array([s.value for s in pol["per_step"]])),
            "loss": float(pol["loss"].value),
            "grads": {k: array(g) for k, g in pi_grads.items()},
            "grad_norm": pi_norm,
            "clip_coef": pi_coef,
            "clip_active": pi_coef < 1.0,
            "adam_exp_avg": {k: array(m) for k, (m, _) in pi_moments.items()},
            "adam_exp_avg_sq": {k: array(v) for k, (_, v) in pi_moments.items()},
            "params_after": {k: array(v) for k, v in pi_after.items()},
            "clip_variant": {"grad_clip_norm": CLIP_VARIANT, "clip_coef": pi_variant_coef,
                             "params_after": {k: array(v) for k, v in pi_variant_after.items()}},
        },
        "target_update": {"params_after": {k: array(v) for k, v in target_after.items()}},
    }
    with open(out_path, "w") as f:
        json.dump(golden, f, separators=(",", ":"))
        f.write("\n")
    print(f"wrote {out_path}: model loss {float(model['total'].value):.6f}, grad norm {norm:.4f} (clip {coef:.4f}), "
          f"policy loss {float(pol['loss'].value):.6f}, grad norm {pi_norm:.4f} (clip {pi_coef:.4f}), "
          f"Q range at t=0 {pol['scale']['range']:.4f}")


if __name__ == "__main__":
    main()
