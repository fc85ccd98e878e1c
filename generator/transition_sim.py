"""Walk a transition in the Drake simulation: gait A for a stride or two, then the transition T,
then gait B for several strides, as one reference (``generator.simulate.simulate``, one pass).

A's strides are placed before T's start (T starts in A's state at its stride boundary); B's
strides follow T from B's state where T handed over (its start, or its mid-stride after an
odd number of steps), moved so B's stance foot stands on T's last foothold.  Modes are numbered
along the whole walk; the stance side and the planned foothold of every mode go with them.
"""

from __future__ import annotations

import numpy as np
from gaitlib.library.piecewise import PiecewiseTrajectory

RATE_HZ = 100.0


def _traj(g) -> PiecewiseTrajectory:
    return PiecewiseTrajectory.from_record(g)


def _stretch(g, t0: float, t1: float, shift: tuple[float, float], rate: float = RATE_HZ) -> dict:
    """Periodic gait ``g`` from its time ``t0`` to ``t1`` (past its end: the next strides, each
    moved by the stride), base moved by ``shift``; the mode of each sample counts strides on
    (stride j's mode m is ``3 j + m``), and the footholds of those modes."""
    traj = _traj(g)
    T = float(np.asarray(g.t)[-1] - np.asarray(g.t)[0])
    n_modes = len(g.stance)
    ts = np.arange(t0, t1 + 1e-9, 1.0 / rate)
    j = np.floor((ts - 1e-12) / T).astype(int)
    j[ts <= 0] = 0
    tau = ts - j * T
    chunks = [traj.sample(tau[j == k]) for k in np.unique(j)]  # one stride at a time (times ascend in each)
    q = np.concatenate([c.q for c in chunks])
    q[:, 0] += j * g.stride[0] + shift[0]
    q[:, 1] += j * g.stride[1] + shift[1]
    v, u, forces = (np.concatenate([getattr(c, k) for c in chunks]) for k in ("v", "u", "forces"))
    mode = np.concatenate([c.mode for c in chunks]).astype(int) + j * n_modes
    fh = np.asarray(g.footholds, dtype=float)
    modes = range(int(mode.min()), int(mode.max()) + 1)
    footholds = [fh[m % n_modes] + (m // n_modes) * np.asarray(g.stride) + np.asarray(shift) for m in modes]
    stance = [g.stance[m % n_modes] for m in modes]
    return {"t": ts - t0, "q": q, "v": v, "u": u, "forces": forces, "mode": mode - int(mode.min()),
            "footholds": footholds, "stance": stance}


def _join(parts: list[dict]) -> dict:
    """Parts in sequence: times continue, modes continue (a part's first mode is the previous
    part's last when the same foot stands on: one stance), the seam sample taken from the later part."""
    out = {k: [] for k in ("t", "q", "v", "u", "forces", "mode")}
    footholds, stance = [], []
    t_off = 0.0
    for i, p in enumerate(parts):
        first = 0
        m_off = len(stance)
        if i and stance and stance[-1] == p["stance"][0]:  # the seam is mid-stance: one mode across it
            m_off -= 1
            p_fh, p_st = p["footholds"][1:], p["stance"][1:]
        else:
            p_fh, p_st = p["footholds"], p["stance"]
        if i:
            for k in out:
                out[k][-1] = out[k][-1][:-1]  # the seam: the later part's sample
        for k in ("q", "v", "u", "forces"):
            out[k].append(p[k][first:])
        out["t"].append(p["t"][first:] + t_off)
        out["mode"].append(p["mode"][first:] + m_off)
        footholds += list(p_fh)
        stance += list(p_st)
        t_off += float(p["t"][-1])
    s = {k: np.concatenate(v) for k, v in out.items()}
    s["footholds"], s["stance"] = np.array(footholds), stance
    return s


def transition_walk(a, t, b, strides_a: int = 2, strides_b: int = 4, t_b: float = 0.0) -> dict:
    """The samples of A (``strides_a`` strides), T, B (``strides_b`` strides from B's time ``t_b``),
    with ``footholds`` and ``stance`` per mode along the walk."""
    T_a = float(np.asarray(a.t)[-1] - np.asarray(a.t)[0])
    T_b = float(np.asarray(b.t)[-1] - np.asarray(b.t)[0])
    back = (-strides_a * a.stride[0], -strides_a * a.stride[1])
    part_a = _stretch(a, 0.0, strides_a * T_a, back)
    tr = _traj(t).sample(np.arange(float(t.t[0]), float(t.t[-1]) + 1e-9, 1.0 / RATE_HZ))
    part_t = {"t": tr.t - tr.t[0], "q": tr.q, "v": tr.v, "u": tr.u, "forces": tr.forces,
              "mode": np.asarray(tr.mode, dtype=int), "footholds": list(np.asarray(t.footholds, dtype=float)),
              "stance": list(t.stance)}
    m_b = int(np.asarray(b.mode)[np.searchsorted(np.asarray(b.t), t_b, side="right") - 1])
    fh_t, fh_b = np.asarray(t.footholds, dtype=float)[-1], np.asarray(b.footholds, dtype=float)[m_b]
    part_b = _stretch(b, t_b, t_b + strides_b * T_b, tuple(fh_t - fh_b))
    return _join([part_a, part_t, part_b])


def simulate_transition(a, t, b, terrain, strides_a: int = 2, strides_b: int = 4, t_b: float = 0.0, **options):
    """Walk A, T, B on ``terrain`` (the transition's) in the Drake simulation: a ``SimReport``."""
    from gaitlib.generator.simulate import simulate

    s = transition_walk(a, t, b, strides_a, strides_b, t_b)
    stride = (float(s["q"][-1, 0] - s["q"][0, 0]), float(s["q"][-1, 1] - s["q"][0, 1]))
    samples = {k: s[k] for k in ("t", "q", "v", "u", "forces", "mode")}
    return simulate(samples, terrain, stride, strides=1, footholds=s["footholds"], stance=s["stance"], **options)
