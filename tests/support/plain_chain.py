"""A straightforward, per-sample numpy/scipy implementation of the whole C-BeFore chain.

Written from the paper (sections III-IV, eqs. 2-9, Algorithms 1-2) and the project's readings
(/work/shared/docs/algorithm-notes.md, the module docs of crates/cbefore-core/src/cascade.rs,
detector.rs, gate.rs and monitor.rs). It never calls cbefore: it is the independent reference
the tests compare the Rust engine with, and the baseline of benches/bench_python.py.

Everything is recomputed from scratch at every sample from plain Python lists (no running
sums, no sorted windows, no cached tables):

* eq. 2 (general form): ``u_p = sum -sign(y_j) w_j``, ``u_q = sum sign(x_j) w_j``,
  ``u_r = sum s_j w_j``.
* detrend: ``x[i] - mean(x[i-W+1..i])`` (NaN until W values, NaN while a non-finite value is in
  the window).
* AC1: two-pass Pearson correlation of ``v[1:]`` with ``v[:-1]`` over the last ``W_AC``
  detrended values; NaN until ``W_AC`` values, with a non-finite value in the window, or when
  either side has zero variance. "Zero" follows the reading in ac1.rs's module doc: a centred
  sum of squares <= 1e-12 of the raw sum of squares.
* detector: last D values of E_k since (re)activation, NaN left out; an output once D values
  were seen and at least ``ceil(min_valid_fraction * D)`` are finite. Prior = median of the
  values >= 0 (0 if none). W1: ``scipy.stats.wasserstein_distance`` for empirical references,
  the exact integral of ``|F_w - F_ref|`` (closed form per segment of the window's step CDF)
  for uniform and normal references. ``Phi_L = W^N / (W^L + W^N)`` (0.5 if both 0), posterior
  eq. 3 (0 if its denominator is 0).
* eq. 7: mean over the K signals, only when all K have an output.
* the monitor is "warming up" (cascade not stepped) until all windows had an aggregate once
  after (re)activation; afterwards a sample where no window has an aggregate is "degraded" and
  the cascade is not stepped either (what monitor.rs does).
* cascade: cascade.rs module doc (expiry first, new detections, LOC now, forecasts, alpha over
  active consecutive small pairs, majority ``sum(A) > L/2``, eq. 9 weights ``n``).
* activity gate: gate.rs module doc.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import special, stats

_INV_SQRT_2PI = 1.0 / math.sqrt(2.0 * math.pi)


def _npdf(z):
    return np.exp(-0.5 * z * z) * _INV_SQRT_2PI


ZERO_VARIANCE_REL = 1e-12

STATE_CODES = {
    "inactive": 0,
    "warming_up": 1,
    "nominal": 2,
    "forecast": 3,
    "loc": 4,
    "degraded": 5,
}

# Betaflight Quad-X (paper Fig. 2): 1 rear-right CW, 2 front-right CCW, 3 rear-left CCW,
# 4 front-left CW. PX4 / ArduPilot Quad-X: 1 front-right CCW, 2 rear-left CCW, 3 front-left CW,
# 4 rear-right CW. (x forward, y right, spin).
LAYOUTS: dict[str, list[tuple[float, float, str]]] = {
    "betaflight-quadx": [(-1, 1, "cw"), (1, 1, "ccw"), (-1, -1, "ccw"), (1, -1, "cw")],
    "px4-quadx": [(1, 1, "ccw"), (-1, -1, "ccw"), (1, -1, "cw"), (-1, 1, "cw")],
    "ardupilot-quadx": [(1, 1, "ccw"), (-1, -1, "ccw"), (1, -1, "cw"), (-1, 1, "cw")],
    # ArduPilot Quad-Plus (FRAME_TYPE 0): 1 right CCW, 2 left CCW, 3 front CW, 4 rear CW.
    "ardupilot-quadplus": [(0, 1, "ccw"), (0, -1, "ccw"), (1, 0, "cw"), (-1, 0, "cw")],
}

AXES = ("u_p", "u_q", "u_r")


def layout_matrix(motors: list[tuple[float, float, str]]) -> np.ndarray:
    """(n_motors, 3) weights of (u_p, u_q, u_r) from motor positions and spins."""
    rows = []
    for x, y, spin in motors:
        s = 1.0 if spin.lower() == "cw" else -1.0
        rows.append([-float(np.sign(y)), float(np.sign(x)), s])
    return np.array(rows, dtype=float)


def eq2_betaflight(w: np.ndarray) -> np.ndarray:
    """The paper's eq. 2 as printed (Betaflight numbering, S_r,1 = +1), shape (N, 3)."""
    w1, w2, w3, w4 = w[:, 0], w[:, 1], w[:, 2], w[:, 3]
    return np.stack([(w3 + w4) - (w1 + w2), (w2 + w4) - (w1 + w3), (w1 + w4) - (w2 + w3)], axis=1)


# ----------------------------------------------------------------------------- references


@dataclass(frozen=True)
class Ref:
    """A reference distribution: ``("empirical", samples)``, ``("uniform", lo, hi)`` or
    ``("normal", mu, sigma)``."""

    kind: str
    params: tuple[float, ...] = ()
    samples: tuple[float, ...] = ()

    @staticmethod
    def empirical(samples) -> Ref:
        return Ref("empirical", samples=tuple(float(v) for v in samples))

    @staticmethod
    def uniform(lo: float, hi: float) -> Ref:
        return Ref("uniform", (float(lo), float(hi)))

    @staticmethod
    def normal(mu: float, sigma: float) -> Ref:
        return Ref("normal", (float(mu), float(sigma)))

    # G(x) = int_-inf^x F ; T(x) = int_x^inf (1 - F)
    def _cdf(self, x):
        if self.kind == "uniform":
            lo, hi = self.params
            return np.clip((x - lo) / (hi - lo), 0.0, 1.0)
        mu, s = self.params
        return special.ndtr((x - mu) / s)

    def _ppf(self, c):
        if self.kind == "uniform":
            lo, hi = self.params
            return lo + c * (hi - lo)
        mu, s = self.params
        return mu + s * special.ndtri(c)

    def _g(self, x):
        if self.kind == "uniform":
            lo, hi = self.params
            h = hi - lo
            return np.where(
                x <= lo, 0.0, np.where(x >= hi, 0.5 * h + (x - hi), (x - lo) ** 2 / (2 * h))
            )
        mu, s = self.params
        z = (x - mu) / s
        return (x - mu) * special.ndtr(z) + s * _npdf(z)

    def _t(self, x):
        if self.kind == "uniform":
            lo, hi = self.params
            h = hi - lo
            return np.where(
                x >= hi, 0.0, np.where(x <= lo, (lo - x) + 0.5 * h, (hi - x) ** 2 / (2 * h))
            )
        mu, s = self.params
        z = (x - mu) / s
        return s * _npdf(z) - (x - mu) * special.ndtr(-z)

    def w1(self, values) -> float:
        """1-Wasserstein distance between the empirical distribution of ``values`` (finite)
        and this reference."""
        v = np.sort(np.asarray(values, dtype=float))
        if v.size == 0:
            return math.nan
        if self.kind == "empirical":
            return float(stats.wasserstein_distance(v, np.asarray(self.samples)))
        n = v.size
        # Left tail: F_w = 0 on (-inf, v[0]); right tail: F_w = 1 on (v[-1], inf).
        total = float(self._g(v[0])) + float(self._t(v[-1]))
        if n > 1:
            a, b = v[:-1], v[1:]
            c = np.arange(1, n) / n  # F_w on (a, b)
            t = np.clip(self._ppf(c), a, b)
            # F < c left of t, F > c right of t (F is increasing).
            gv = self._g(v)
            ga, gb, gt = gv[:-1], gv[1:], self._g(t)
            seg = c * (t - a) - (gt - ga) + (gb - gt) - c * (b - t)
            total += float(np.sum(np.where(b > a, seg, 0.0)))
        return total


def ref_from_json(obj: dict) -> Ref:
    kind = obj["kind"]
    if kind == "empirical":
        return Ref.empirical(obj["atoms"])
    if kind == "uniform":
        return Ref.uniform(obj["lo"], obj["hi"])
    return Ref.normal(obj["mu"], obj["sigma"])


# ----------------------------------------------------------------------------- config


def _ac1_window(signal: dict) -> int:
    """The AC1 window of a profile signal (version 2: ``indicator``; version 1: ``ac1_window``).
    The plain chain implements the paper's AC1 only."""
    ind = signal.get("indicator", {"kind": "ac1", "window": signal.get("ac1_window")})
    if ind["kind"] != "ac1":
        raise NotImplementedError(f"plain chain: indicator {ind['kind']!r}")
    return int(ind["window"])


@dataclass
class PlainConfig:
    layout: np.ndarray  # (n_motors, 3)
    signals: list[tuple[int, int, int]]  # (axis index, detrend W, AC1 window)
    windows: list[int]
    threshold: float
    refs: list[tuple[Ref, Ref]]  # (loc, nominal) per signal
    rate_hz: float = 500.0
    min_valid_fraction: float = 0.5
    idle_speed: float = 0.0
    settle_time_s: float = 0.0
    use_armed_flag: bool = True
    extra: dict = field(default_factory=dict)

    @staticmethod
    def from_profile_json(text: str) -> PlainConfig:
        """Reads a cbefore profile document with the json module (no cbefore call)."""
        doc = json.loads(text)
        c = doc["config"]
        motors = [(m["x"], m["y"], m["spin"]) for m in doc["layout"]["motors"]]
        return PlainConfig(
            layout=layout_matrix(motors),
            signals=[
                (AXES.index(s["signal"]), s["detrend_window"], _ac1_window(s)) for s in c["signals"]
            ],
            windows=list(c["detector_windows"]),
            threshold=c["threshold"],
            refs=[
                (ref_from_json(r["loc"]), ref_from_json(r["nominal"])) for r in doc["references"]
            ],
            rate_hz=c["sample_rate_hz"],
            min_valid_fraction=c["min_valid_fraction"],
            idle_speed=c["gate"]["idle_speed"],
            settle_time_s=c["gate"]["settle_time_s"],
            use_armed_flag=c["gate"]["use_armed_flag"],
        )


# ----------------------------------------------------------------------------- pieces


def detrend_last(xs: list[float], w: int) -> float:
    if len(xs) < w:
        return math.nan
    win = np.asarray(xs[-w:])
    if not np.all(np.isfinite(win)):
        return math.nan
    with np.errstate(over="ignore", invalid="ignore"):
        return float(win[-1] - np.mean(win))


def ac1_of(v: np.ndarray) -> float:
    """Lag-1 autocorrelation of one window (pandas ``Series.autocorr(1)``), NaN if undefined."""
    if v.size < 3 or not np.all(np.isfinite(v)):
        return math.nan
    a, b = v[:-1], v[1:]
    with np.errstate(over="ignore", invalid="ignore"):  # huge inputs: inf/NaN sums -> NaN
        ca, cb = a - a.mean(), b - b.mean()
        saa, sbb = float(np.dot(ca, ca)), float(np.dot(cb, cb))
        raa, rbb = float(np.dot(a, a)), float(np.dot(b, b))
        if not (saa > ZERO_VARIANCE_REL * raa and sbb > ZERO_VARIANCE_REL * rbb):
            return math.nan
        r = float(np.dot(ca, cb)) / math.sqrt(saa * sbb)
    if math.isnan(r):
        return math.nan
    return min(1.0, max(-1.0, r))


def ac1_last(xs: list[float], w: int) -> float:
    if len(xs) < w:
        return math.nan
    return ac1_of(np.asarray(xs[-w:]))


def posterior(prior: float, w_loc: float, w_nom: float) -> float:
    """Eqs. 3-6 with the documented degenerate cases."""
    total = w_loc + w_nom
    phi_l = w_nom / total if total > 0 else 0.5
    phi_n = 1.0 - phi_l
    num = prior * phi_l
    den = num + (1.0 - prior) * phi_n
    if not den > 0:
        return 0.0
    return min(1.0, max(0.0, num / den))


def prior_of(finite: np.ndarray) -> float:
    pos = finite[finite >= 0]
    return float(np.median(pos)) if pos.size else 0.0


def detector(
    es: list[float], d: int, min_valid: int, loc: Ref, nom: Ref
) -> tuple[float, float, float, float] | None:
    """(prior, W^L, W^N, posterior) of the last ``d`` values of ``es``, or None."""
    if len(es) < d:
        return None
    win = np.asarray(es[-d:])
    fin = win[np.isfinite(win)]
    if fin.size < min_valid:
        return None
    p = min(1.0, max(0.0, prior_of(fin)))
    wl, wn = loc.w1(fin), nom.w1(fin)
    return p, wl, wn, posterior(p, wl, wn)


class PlainCascade:
    """Algorithms 1-2 with the readings of cascade.rs's module doc."""

    def __init__(self, windows: list[int], threshold: float) -> None:
        self.windows = list(windows)
        self.lam = threshold
        d = len(windows)
        self.active = [False] * d
        self.deadline = [0] * (d - 1)
        self.detected_at = [0] * (d - 1)

    def reset(self) -> None:
        self.active = [False] * len(self.windows)

    def step(self, i: int, probs: list[float | None]):
        d = len(self.windows)
        small = d - 1
        big = self.windows[-1]
        for w in range(small):
            if self.active[w] and i > self.deadline[w]:
                self.active[w] = False
        new = [
            probs[w] is not None and probs[w] >= self.lam and not self.active[w] for w in range(d)
        ]
        if new[-1]:
            return new, list(self.active), 0.0, True
        for w in range(small):
            if new[w]:
                self.deadline[w] = i + (big - self.windows[w])
                self.detected_at[w] = i
                self.active[w] = True
        alpha = [1.0] * small
        for n in range(small - 1):
            if self.active[n] and self.active[n + 1]:
                gap = self.detected_at[n + 1] - self.detected_at[n]
                alpha[n] = min(max(gap, 0) / (self.windows[n + 1] - self.windows[n]), 1.0)
        n_active = sum(self.active[:small])
        dt = None
        if n_active > small / 2:
            num = sum(
                (n + 1) * alpha[n] * (self.deadline[n] - i) for n in range(small) if self.active[n]
            )
            den = sum(n + 1 for n in range(small) if self.active[n])
            dt = num / den
        return new, list(self.active), dt, False


# ----------------------------------------------------------------------------- monitor


class PlainMonitor:
    def __init__(self, cfg: PlainConfig) -> None:
        self.cfg = cfg
        self.k = len(cfg.signals)
        self.d = len(cfg.windows)
        self.min_valid = [
            max(1, min(w, math.ceil(cfg.min_valid_fraction * w))) for w in cfg.windows
        ]
        # round half away from zero (settle samples)
        self.settle = math.floor(cfg.settle_time_s * cfg.rate_hz + 0.5)
        self.i = 0
        self.held = 0
        self.gate_active = False
        self.last_condition = False
        self.cascade = PlainCascade(cfg.windows, cfg.threshold)
        self._restart()

    def _restart(self) -> None:
        self.u = [[] for _ in range(self.k)]
        self.x = [[] for _ in range(self.k)]
        self.e = [[] for _ in range(self.k)]
        self.ready = False
        self.cascade.reset()

    def _gate(self, speeds: np.ndarray, armed: bool | None) -> str:
        cfg = self.cfg
        armed_ok = not (cfg.use_armed_flag and armed is False)
        if np.all(np.isfinite(speeds)):
            mean_abs = float(np.mean(np.abs(speeds)))
            speed_ok = cfg.idle_speed <= 0 or mean_abs >= cfg.idle_speed
        else:
            speed_ok = self.last_condition
        cond = armed_ok and speed_ok
        self.last_condition = cond
        if not cond:
            self.gate_active = False
            self.held = 0
            return "inactive"
        if self.gate_active:
            return "active"
        self.held += 1
        if self.held > self.settle:
            self.gate_active = True
            return "activated"
        return "settling"

    def step(self, speeds, armed: bool | None = None) -> dict:
        speeds = np.asarray(speeds, dtype=float)
        k, d = self.k, self.d
        i = self.i
        self.i += 1
        out = {
            "sample": i,
            "state": "inactive",
            "detrended": [math.nan] * k,
            "ews": [math.nan] * k,
            "posterior": [[math.nan] * d for _ in range(k)],
            "window_probability": [math.nan] * d,
            "new_detection": [False] * d,
            "active": [False] * d,
            "dt_loc_s": math.nan,
            "loc_now": False,
        }
        g = self._gate(speeds, armed)
        if g in ("inactive", "settling"):
            return out
        if g == "activated":
            self._restart()
        u_all = speeds @ self.cfg.layout
        for s, (axis, wd, wa) in enumerate(self.cfg.signals):
            u = float(u_all[axis])
            self.u[s].append(u if math.isfinite(u) else math.nan)
            xd = detrend_last(self.u[s], wd)
            self.x[s].append(xd)
            e = ac1_last(self.x[s], wa)
            self.e[s].append(e)
            out["detrended"][s] = xd
            out["ews"][s] = e
            loc, nom = self.cfg.refs[s]
            for w, dw in enumerate(self.cfg.windows):
                r = detector(self.e[s], dw, self.min_valid[w], loc, nom)
                out["posterior"][s][w] = math.nan if r is None else r[3]
        aggs: list[float | None] = []
        for w in range(d):
            col = [out["posterior"][s][w] for s in range(k)]
            aggs.append(None if any(math.isnan(p) for p in col) else sum(col) / k)
            out["window_probability"][w] = math.nan if aggs[w] is None else aggs[w]
        complete = all(a is not None for a in aggs)
        anyc = any(a is not None for a in aggs)
        if complete:
            self.ready = True
        if not self.ready or not anyc:
            out["state"] = "degraded" if self.ready else "warming_up"
            return out
        new, active, dt, loc_now = self.cascade.step(i, aggs)
        out["new_detection"] = new
        out["active"] = active
        out["loc_now"] = loc_now
        out["dt_loc_s"] = math.nan if dt is None else dt / self.cfg.rate_hz
        if loc_now:  # a warning is never masked by "degraded"
            out["state"] = "loc"
        elif dt is not None:
            out["state"] = "forecast"
        elif not np.all(np.isfinite(speeds)) or not complete:
            out["state"] = "degraded"
        else:
            out["state"] = "nominal"
        return out

    def run(self, rpm, armed=None) -> dict[str, np.ndarray]:
        rows = [
            self.step(rpm[j], None if armed is None else bool(armed[j])) for j in range(len(rpm))
        ]
        return collect(rows, self.k, self.d)


def collect(rows: list[dict], k: int, d: int) -> dict[str, np.ndarray]:
    n = len(rows)
    return {
        "sample": np.array([r["sample"] for r in rows], dtype=np.uint64),
        "state": np.array([STATE_CODES[r["state"]] for r in rows], dtype=np.uint8),
        "detrended": np.array([r["detrended"] for r in rows], dtype=float).reshape(n, k),
        "ews": np.array([r["ews"] for r in rows], dtype=float).reshape(n, k),
        "posterior": np.array([r["posterior"] for r in rows], dtype=float).reshape(n, k, d),
        "window_probability": np.array([r["window_probability"] for r in rows]).reshape(n, d),
        "new_detection": np.array([r["new_detection"] for r in rows], dtype=bool).reshape(n, d),
        "active": np.array([r["active"] for r in rows], dtype=bool).reshape(n, d),
        "dt_loc_s": np.array([r["dt_loc_s"] for r in rows], dtype=float),
        "loc_now": np.array([r["loc_now"] for r in rows], dtype=bool),
    }


def run_plain(profile_json: str, rpm, armed=None) -> dict[str, np.ndarray]:
    """The whole chain on an (N, n_motors) array for a profile document."""
    return PlainMonitor(PlainConfig.from_profile_json(profile_json)).run(np.asarray(rpm), armed)


# ----------------------------------------------------------------------------- synthetic data


def loc_like_rpm(
    n: int, *, seed: int = 0, base: float = 20_000.0, ramp_start: float = 0.3, phi_end=0.99
) -> np.ndarray:
    """Rotor speeds whose differences carry AR(1) noise with a coefficient ramping from 0.2 to
    ``phi_end`` (critical slowing down), plus white measurement noise, (n, 4)."""
    rng = np.random.default_rng(seed)
    start = int(ramp_start * n)
    phi = np.full(n, 0.2)
    phi[start:] = np.linspace(0.2, phi_end, n - start)
    out = np.empty((n, 4))
    state = np.zeros(4)
    for j in range(n):
        state = phi[j] * state + rng.normal(0.0, 30.0, 4)
        out[j] = base + state + rng.normal(0.0, 1.0, 4)
    return out
