"""``pamcts report``: a recorded run's figures (PNG, matplotlib) and a short text summary.

Times are seconds since the first recorded state or params message (the simulator's start when the
recording began before it), on the recorder's clock (log times). The
state-to-decision latency is a decision's log time minus the publish time (``wall_time``) of the
state it answers, as ``pamcts demo`` measures it.
"""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from agent.experiments.stats import mean_se
from agent.nodes.recording import Recording

#: At most this many params keys get a panel of their own.
MAX_PARAM_PANELS = 3


def _flat(params: dict[str, Any]) -> dict[str, float]:
    """The numbers of a params dict, one per key (a vector gives ``key[i]`` entries)."""
    out = {}
    for k, v in params.items():
        if isinstance(v, int | float) and not isinstance(v, bool):
            out[k] = float(v)
        elif isinstance(v, list | tuple) and all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
            out.update({f"{k}[{i}]": float(x) for i, x in enumerate(v)})
    return out


class RunData:
    """The series of one recording that the figures and the summary are made of."""

    def __init__(self, rec: Recording) -> None:
        self.rec = rec
        first = next((m for m in rec.messages if m.kind in ("state", "true_params")), None)
        self.t0 = (first or (rec.messages[0] if rec.messages else None)).log_ns if rec.messages else 0
        self.decisions = rec.decoded("decision")
        self.states = rec.decoded("state")
        self.true = self._distinct([(self.t(r), m) for r, m in rec.decoded("true_params")])
        self.estimates = [(self.t(r), m) for r, m in rec.decoded("param_estimate")]
        self.alphas = [(self.t(r), m) for r, m in rec.decoded("alpha_selected")]
        self.changes = [(self.t(r), m) for r, m in rec.decoded("change")]
        self.returns = self._episode_returns()
        self.latency_ms = self._latencies()

    @staticmethod
    def _distinct(true: list[tuple[float, Any]]) -> list[tuple[float, Any]]:
        """The true params as they changed: one that repeats the version and params before it (the recorder's
        start-up question and the simulator's own publication of the same params) is dropped."""
        out: list[tuple[float, Any]] = []
        for t, m in true:
            if not out or (m.version, m.params) != (out[-1][1].version, out[-1][1].params):
                out.append((t, m))
        return out

    def t(self, r: Any) -> float:
        return (r.log_ns - self.t0) / 1e9

    def _episode_returns(self) -> list[tuple[int, float, int]]:
        """(episode, return, params version at its end) for every episode that ended in the recording."""
        totals: dict[int, float] = defaultdict(float)
        out = []
        for _, s in self.states:
            totals[s.episode] += s.reward
            if s.terminated or s.truncated:
                out.append((s.episode, totals.pop(s.episode), s.params_version))
        return out

    def _latencies(self) -> np.ndarray:
        return np.asarray([(r.log_ns - sr.publish_ns) / 1e6 for r, _, sr, _ in self.rec.answered() if sr is not None],
                          dtype=float)

    def param_keys(self) -> list[str]:
        """The params keys worth a panel: those whose value changes (true or estimated), else the first."""
        series: dict[str, set[float]] = defaultdict(set)
        for _, m in [*self.true, *self.estimates]:
            for k, v in _flat(m.params).items():
                series[k].add(round(v, 9))
        varying = [k for k, vs in series.items() if len(vs) > 1]
        return (varying or list(series)[:1])[:MAX_PARAM_PANELS]


def summarize(rec: Recording) -> dict[str, Any]:
    """The run in numbers: counts, deadline misses, returns per params version (mean ± s.e.), α, latencies."""
    d = RunData(rec)
    ms = np.asarray([m.decision_ms for _, m in d.decisions], dtype=float)
    its = np.asarray([m.iterations for _, m in d.decisions], dtype=float)
    by_version: dict[int, list[float]] = defaultdict(list)
    for _, ret, v in d.returns:
        by_version[v].append(ret)
    returns = {}
    for v, xs in sorted(by_version.items()):
        mean, se = mean_se(xs)
        returns[str(v)] = {"episodes": len(xs), "mean": round(mean, 4), "se": round(se, 4)}
    topics: dict[str, int] = defaultdict(int)
    for m in rec.messages:
        topics[m.topic] += 1

    def pct(a: np.ndarray, q: float) -> float | None:
        return round(float(np.percentile(a, q)), 3) if a.size else None

    return {
        "recording": rec.path, "run": rec.run, "env": rec.env, "truncated": rec.truncated,
        "pamcts_version": rec.metadata.get("pamcts", {}).get("pamcts_version"),
        "duration_s": round((rec.messages[-1].log_ns - rec.messages[0].log_ns) / 1e9, 3) if rec.messages else 0.0,
        "messages": len(rec.messages), "topics": dict(topics),
        "decisions": len(d.decisions), "deadline_misses": int(sum(not m.deadline_met for _, m in d.decisions)),
        "late_states": int(sum(m.late for _, m in d.states)), "states": len(d.states),
        "episodes": len(d.returns), "returns_by_params_version": returns,
        "true_params": [{"t": round(t, 3), "version": m.version, "params": m.params} for t, m in d.true],
        "estimates": len(d.estimates),
        "alpha_selections": [{"t": round(t, 3), "alpha": m.alpha, "params_version": m.params_version,
                              "sweep_ms": round(m.sweep_ms, 1)} for t, m in d.alphas],
        "decision_ms_p50": pct(ms, 50), "decision_ms_p99": pct(ms, 99), "iterations_p50": pct(its, 50),
        "e2e_ms_p50": pct(d.latency_ms, 50), "e2e_ms_p99": pct(d.latency_ms, 99),
    }


def format_summary(s: dict[str, Any]) -> str:
    """The summary as a few lines of text."""
    lines = [f"run {s['run']} ({s['env']}), {s['duration_s']:.1f} s, {s['messages']} messages on "
             f"{len(s['topics'])} topics{' (file cut short)' if s['truncated'] else ''}",
             f"decisions {s['decisions']}, deadline misses {s['deadline_misses']} (late states {s['late_states']}), "
             f"decision ms p50 {s['decision_ms_p50']} p99 {s['decision_ms_p99']}, iterations p50 "
             f"{s['iterations_p50']}, state→decision ms p50 {s['e2e_ms_p50']} p99 {s['e2e_ms_p99']}"]
    for v, r in s["returns_by_params_version"].items():
        lines.append(f"params v{v}: return {r['mean']:g} ± {r['se']:g} (mean ± s.e., {r['episodes']} episodes)")
    for p in s["true_params"]:
        lines.append(f"true params v{p['version']} at {p['t']:.1f} s: {p['params']}")
    for a in s["alpha_selections"]:
        lines.append(f"α = {a['alpha']:g} for model v{a['params_version']} at {a['t']:.1f} s "
                     f"(sweep {a['sweep_ms']:.0f} ms)")
    return "\n".join(lines)


def _plt() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig: Any, path: Path) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    _plt().close(fig)
    return str(path)


def _mark_changes(ax: Any, d: RunData) -> None:
    for i, (t, _) in enumerate(d.changes):
        ax.axvline(t, color="grey", ls="--", lw=1, label="change injected" if i == 0 else None)


def _alpha_params(d: RunData, path: Path) -> str:
    plt = _plt()
    pkeys = d.param_keys()
    fig, axes = plt.subplots(1 + len(pkeys), 1, figsize=(9, 2.6 * (1 + len(pkeys))), sharex=True, squeeze=False)
    ax = axes[0][0]
    ax.step([d.t(r) for r, _ in d.decisions], [m.alpha for _, m in d.decisions], where="post",
            label="α of each decision")
    for i, (t, m) in enumerate(d.alphas):
        ax.plot(t, m.alpha, "o", color="C3", label="α sweep result" if i == 0 else None)
        ax.annotate(f"model v{m.params_version}: α={m.alpha:g}", (t, m.alpha), textcoords="offset points",
                    xytext=(5, 5), fontsize=8)
    ax.set_ylim(-0.05, 1.1)
    ax.set_ylabel("α")
    ax.set_title(f"run {d.rec.run}: α and params over time")
    _mark_changes(ax, d)
    ax.legend(fontsize=8, loc="lower right")
    end = d.t(d.rec.messages[-1]) if d.rec.messages else 0.0
    for (row,), key in zip(axes[1:], pkeys, strict=True):
        tt = [t for t, m in d.true if key in _flat(m.params)]
        vv = [_flat(m.params)[key] for t, m in d.true if key in _flat(m.params)]
        if tt:
            row.step([*tt, end], [*vv, vv[-1]], where="post", color="C0", label="true")
        et = [(t, _flat(m.params)[key], m.sigma.get(key.split("[")[0], 0.0)) for t, m in d.estimates
              if key in _flat(m.params)]
        if et:
            row.errorbar([x[0] for x in et], [x[1] for x in et], yerr=[x[2] for x in et], fmt="x", color="C1",
                         capsize=3, label="estimate (± σ)")
        _mark_changes(row, d)
        row.set_ylabel(key)
        row.legend(fontsize=8, loc="best")
    axes[-1][0].set_xlabel("time since the simulator's first message (s)")
    return _save(fig, path)


def _returns(d: RunData, path: Path) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    versions = sorted({v for _, _, v in d.returns})
    for i, v in enumerate(versions):
        eps = [(e, r) for e, r, vv in d.returns if vv == v]
        mean, se = mean_se([r for _, r in eps])
        ax.bar([e for e, _ in eps], [r for _, r in eps], color=f"C{i % 10}",
               label=f"params v{v}: {mean:.3g} ± {se:.2g} (mean ± s.e., {len(eps)} episodes)")
    if not d.returns:
        ax.text(0.5, 0.5, "no episode ended in this recording", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("episode")
    ax.set_ylabel("return")
    ax.set_title(f"run {d.rec.run}: episode returns per params version (at the episode's end)")
    if d.returns:
        ax.legend(fontsize=8)
    return _save(fig, path)


def _latency(d: RunData, path: Path) -> str:
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    lat = d.latency_ms
    if lat.size:
        ax.hist(lat, bins=min(60, max(10, lat.size // 10)), color="C0")
        for q, ls in ((50, "-"), (99, "--")):
            v = float(np.percentile(lat, q))
            ax.axvline(v, color="C3", ls=ls, label=f"p{q} {v:.2f} ms")
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "no decision answered a recorded state", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("state published → decision received (ms)")
    ax.set_ylabel("decisions")
    ax.set_title(f"run {d.rec.run}: state-to-decision latency ({lat.size} decisions)")
    return _save(fig, path)


def _decision_time(d: RunData, path: Path) -> str:
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(9, 5), sharex=True)
    t = np.asarray([d.t(r) for r, _ in d.decisions])
    ms = np.asarray([m.decision_ms for _, m in d.decisions])
    met = np.asarray([m.deadline_met for _, m in d.decisions], dtype=bool)
    a1.plot(t[met], np.maximum(ms[met], 0.01), ".", ms=3, label="on time")
    if (~met).any():
        a1.plot(t[~met], ms[~met], "x", ms=4, color="C3", label=f"deadline missed ({int((~met).sum())})")
    a1.set_yscale("log")
    a1.set_ylabel("decision time (ms, log)")
    a1.set_title(f"run {d.rec.run}: decision time and search iterations")
    a1.legend(fontsize=8)
    a2.plot(t, [m.iterations for _, m in d.decisions], ".", ms=3, color="C2")
    a2.set_ylabel("iterations")
    a2.set_xlabel("time since the simulator's first message (s)")
    for ax in (a1, a2):
        _mark_changes(ax, d)
    return _save(fig, path)


FIGURES = {"alpha_params.png": _alpha_params, "returns.png": _returns, "latency.png": _latency,
           "decisions.png": _decision_time}


def draw(rec: Recording, out_dir: str) -> list[str]:
    """Write the run's figures into ``out_dir``; returns their paths."""
    from agent.models import ParamError

    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ParamError("--out", f"{out_dir}: {e.strerror}") from None
    d = RunData(rec)
    return [fn(d, out / name) for name, fn in FIGURES.items()]
