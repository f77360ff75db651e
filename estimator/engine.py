"""The estimator engine: forward EKF and offline smoother over chunks of a log.

Memory does not grow with the log: the smoother's forward pass keeps what the backward
pass needs for the log's last steps, as many as ``STORE_BUDGET`` holds (all of a log of
a few minutes), and one checkpoint of the state and covariance every ``segment`` steps
before them (on disk); walking the segments backwards, it filters those earlier
segments again from their checkpoints to recover the priors, then applies the modified
Bryson-Frazier recursion (:func:`estimator._kernels.run_backward`). The cost is one
filter pass plus the backward recursion on a short log, and up to two filter passes
plus the backward recursion on a long one.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.stats import chi2

from formats.atomic import scratch_directory
from model.lacing import pick_orders
from model.params import ShearerParams
from model.plant import FORCE_NAMES, N_STATE
from model.shaping import FORCE_DRUM, ShapingDesign

from . import _kernels as K
from .noise import EkfNoise, kind_sd
from .problem import GROUPS, Grid, Problem

__all__ = ["ChunkOutput", "Engine"]

#: Scale of the state (the covariance is kept for x / d): 1 mm/s for velocities, 1 kN
#: (kN m) for the force states.
VELOCITY_SCALE = 1e-3
FORCE_SCALE = 1e3
MAX_ROWS = 24
#: Memory the smoother's forward pass may keep for the backward pass [bytes]: about 50 kB
#: a step at the default design, so the last ~150 s of a log are not filtered twice (and
#: an 8-hour shift stays well under 2 GB).
STORE_BUDGET = 384 * 2**20
#: Level of a drum's cutting loads [N, N m] below which their common-mode step noise
#: (:attr:`EkfNoise.step_common`) fades: a drum out of the coal has no direction to
#: scale along (cutting drums carry 15-60 kN).
COMMON_FLOOR = 2e3
#: The loads of each drum whose steps share the common mode, (F_y, T_c) of the left and
#: the right drum (FORCE_NAMES indices). F_x is left out: the leading drum's F_x carries
#: a broadband part of its own (0.6-1.2 Hz, off the drum orders: its first principal
#: component with F_y and T_c lies 25-57 deg off their levels' direction on seeds 1, 5
#: and 202, the trailing drum's 7-13 deg), and with it in the mode F_xr's smoother RMSE
#: rose 0.82 -> 0.95 % (seed 1) and 0.95 -> 1.13 % (seed 5).
COMMON_LOADS = ((4, 6), (5, 7))

ProgressFn = Callable[[float, float], None]


@dataclass(slots=True)
class ChunkOutput:
    """Per-step results of steps ``[k0, k1)``."""

    k0: int
    k1: int
    forces: np.ndarray      # (N, 8)
    sigma: np.ndarray       # (N, 8)
    nis: np.ndarray         # (N,)
    rows: np.ndarray        # (N,) measurement rows used
    gated: np.ndarray       # (N,) bitmask of gated channel groups
    face_m: np.ndarray      # (N,)
    drum_theta: np.ndarray  # (N, 2)


class Engine:
    """Augmented-state EKF for one parameter set, shaping design and noise model."""

    def __init__(self, params: ShearerParams, design: ShapingDesign, noise: EkfNoise,
                 grid: Grid, strain_gains: Sequence[float], *, segment: int = 256,
                 gating: bool = True, exclude: Sequence[str] = (),
                 store_budget: int = STORE_BUDGET) -> None:
        self.params = params
        #: the design with the pick lines of :attr:`EkfNoise.pick_lines` added
        self.design = design = with_pick_lines(design, noise, params)
        self.noise = noise
        self.grid = grid
        self.segment = segment
        self.store_budget = store_budget
        self.pv = params.plant_vector()
        force_of, order_of, kind_of, _ = design.layout()
        self.force_of = force_of.astype(np.int64)
        self.order_of = order_of.astype(np.int64)
        self.kind_of = kind_of.astype(np.int64)
        self.drum_of = np.array(FORCE_DRUM, dtype=np.int64)
        self.n_f = design.n_states
        self.n = N_STATE + self.n_f
        self.d = np.concatenate([np.full(N_STATE, VELOCITY_SCALE), np.full(self.n_f, FORCE_SCALE)])
        step = np.array(noise.step_density) ** 2
        harm = np.array(noise.harmonic_density) ** 2
        rolloff = np.minimum(1.0, 2.0 / np.maximum(self.order_of, 1)) ** (
            2.0 * noise.harmonic_rolloff)
        self.q_f = np.where(self.kind_of == 0, step[self.force_of],
                            harm[self.force_of] * rolloff)
        picks = np.isin(self.order_of, pick_orders(params.drum)) & (self.kind_of > 0)
        picks &= np.array(noise.pick_lines)[self.force_of]
        self.q_f = np.where(picks, noise.pick_density ** 2, self.q_f)
        # the step states of each drum's cutting loads (-1: a load without a step)
        self.common_idx = np.full((2, len(COMMON_LOADS[0])), -1, dtype=np.int64)
        for g, loads in enumerate(COMMON_LOADS):
            idx = [np.flatnonzero((self.force_of == f) & (self.kind_of == 0)) for f in loads]
            if all(i.size == 1 for i in idx):
                self.common_idx[g] = [int(i[0]) for i in idx]
        self.common = np.array([noise.step_common, COMMON_FLOOR])
        # Plant process noise: the known inputs are measured with noise (0.5-1 % of full
        # scale, sampled at their rate), which enters as process noise through G; plus a
        # small density for the paper model's omissions.
        s = params.sensors
        self.u_density = np.array([
            s.haulage_force_sd ** 2 / s.haulage_rate, s.haulage_force_sd ** 2 / s.haulage_rate,
            s.drive_torque_sd ** 2 / s.cutter_rate, s.drive_torque_sd ** 2 / s.cutter_rate,
            s.cylinder_moment_sd ** 2 / s.hydraulics_rate,
            s.cylinder_moment_sd ** 2 / s.hydraulics_rate])
        self.kind_sd = kind_sd(params)
        from model.measurement import MEASUREMENT_NAMES

        for name in exclude:   # an infinite sd: the row carries no information
            self.kind_sd[MEASUREMENT_NAMES.index(name)] = np.inf
        # variance of one sample of each known input (enters the innovation covariance)
        self.u_var = np.array([s.haulage_force_sd, s.haulage_force_sd, s.drive_torque_sd,
                               s.drive_torque_sd, s.cylinder_moment_sd,
                               s.cylinder_moment_sd]) ** 2
        self.strain_gain = np.array([float(g) for g in strain_gains])
        kinds = np.full((len(GROUPS), 3), -1, dtype=np.int64)
        nk = np.zeros(len(GROUPS), dtype=np.int64)
        for g, spec in enumerate(GROUPS):
            kinds[g, : len(spec.kinds)] = spec.kinds
            nk[g] = len(spec.kinds)
        self.group_kinds = kinds
        self.group_nk = nk
        # one vectorised call (24 scalar ones cost ~3 ms, 5 % of filtering 10 s of log)
        rows = np.arange(1, MAX_ROWS + 1)
        self.gate = np.concatenate([[np.inf], chi2.isf(noise.gate_probability, rows)
                                    if gating else np.full(MAX_ROWS, np.inf)])
        self.gated_count = np.zeros(len(GROUPS), dtype=np.int64)
        self.gate_run = np.zeros(len(GROUPS), dtype=np.int64)
        # broadband part of the forces that no shaping filter holds (per sample variance)
        self.f_var = np.array(noise.force_residual) ** 2
        self._init_state()

    # -- state ------------------------------------------------------------------------
    def _init_state(self) -> None:
        self.xs = np.zeros(self.n)
        sig_p = np.array([0.2, 0.05, 0.02, 0.05, 0.05, 1.0, 1.0]) / VELOCITY_SCALE
        typical = np.array([4e5, 4e5, 1e5, 1e5, 1e5, 1e5, 1.5e5, 1.5e5])
        sig_f = np.where(self.kind_of == 0, typical[self.force_of],
                         0.3 * typical[self.force_of]) / FORCE_SCALE
        self.P = np.diag(np.concatenate([sig_p, sig_f]) ** 2)
        self.first = True

    @property
    def Ppp(self) -> np.ndarray:
        return self.P[:N_STATE, :N_STATE]

    @property
    def Ppf(self) -> np.ndarray:
        return self.P[:N_STATE, N_STATE:]

    @property
    def Pff(self) -> np.ndarray:
        return self.P[N_STATE:, N_STATE:]

    def _Qc_p(self, theta_p: np.ndarray, s_f: float) -> np.ndarray:
        from model import plant

        _, B, G = plant.state_jacobians(np.zeros(N_STATE), theta_p, self.pv, s_f, False)
        Q = (G * self.u_density) @ G.T
        Q += np.eye(N_STATE) * self.noise.plant_accel_density ** 2
        # ... which also drives the velocities: white over its correlation time
        Q += (B * (self.f_var * self.noise.residual_time)) @ B.T
        return Q

    # -- kernels ------------------------------------------------------------------------
    def _run(self, prob: Problem, a: int, b: int, out: ChunkOutput,
             store: dict[str, np.ndarray] | None,
             first: bool) -> None:
        """Filter steps [a, b) (absolute) of ``prob`` in place on the engine state."""
        i0, i1 = a - prob.k0, b - prob.k0
        n_st = b - a
        if store is None:
            st = _empty_store(self.n, self.n_f)
            do_store = False
        else:
            st = store
            do_store = True
        mid = (i0 + i1) // 2
        Qc = self._Qc_p(prob.theta_p[mid], float(prob.s_f[mid]))
        ptr = prob.step_ptr[i0: i1 + 1]
        o0, o1 = int(ptr[0]), int(ptr[-1])
        K.run_filter(
            0, n_st, first, self.xs, self.P, self.d, self.grid.dt,
            prob.theta_p[i0:i1], prob.s_f[i0:i1], prob.u_mid[i0:i1], prob.u_k[i0:i1],
            prob.drum_theta[i0:i1], prob.drum_omega[i0:i1], *prob.inputs_before(i0), self.pv,
            self.force_of, self.order_of, self.kind_of, self.drum_of, self.q_f, Qc,
            self.common_idx, self.common,
            ptr - o0, prob.obs_group[o0:o1], prob.obs_tau[o0:o1], prob.obs_z[o0:o1],
            self.group_kinds, self.group_nk, self.kind_sd, self.strain_gain, self.gate,
            self.u_var, self.f_var, self.noise.max_gated, self.gate_run, prob.u_rate[i0:i1],
            out.forces[i0:], out.sigma[i0:], out.nis[i0:], out.rows[i0:], out.gated[i0:],
            self.gated_count, do_store,
            st["x"], st["hP"], st["top"], st["W"], st["Hw"], st["e"], st["m"], st["hf"],
        )
        bad = np.nonzero(out.rows[i0:i1] < 0)[0]
        if bad.size:
            from .errors import DivergedError

            t = (a + int(bad[0])) * self.grid.dt
            raise DivergedError(
                f"the estimator diverged {t:.1f} s into the log (state no longer finite); "
                "the shaping-filter design does not fit these forces: try --design harmonic7")

    def _new_output(self, prob: Problem) -> ChunkOutput:
        N = prob.n
        return ChunkOutput(prob.k0, prob.k1, np.zeros((N, 8)), np.zeros((N, 8)),
                           np.zeros(N), np.zeros(N, dtype=np.int64),
                           np.zeros(N, dtype=np.int64), prob.face_m.copy(),
                           prob.drum_theta.copy())

    def filter(self, chunks: Iterator[Problem]) -> Iterator[ChunkOutput]:
        """The causal filter: yields one output per chunk, in order."""
        for prob in chunks:
            out = self._new_output(prob)
            self._run(prob, prob.k0, prob.k1, out, None, self.first)
            self.first = False
            yield out

    def smooth(self, chunk_at: Callable[[int], Problem], n_chunks: int,
               progress: ProgressFn | None = None) -> Iterator[tuple[ChunkOutput, ChunkOutput]]:
        """Filter forwards, then smooth backwards.

        ``chunk_at(i)`` must return the same problem every time it is called. Yields
        ``(filtered, smoothed)`` per chunk in *reverse* order.

        The forward pass keeps what the backward pass needs (:func:`_empty_store`) for
        the segments in the grid's last ``store_budget`` bytes' worth of steps (all of a
        short log), and a checkpoint (state, covariance, gating runs) at the start of
        every earlier segment, which the backward pass filters again from it.
        """
        seg = self.segment
        retain_from = self.grid.n_steps - self.store_budget // _store_bytes(self.n, self.n_f)
        with scratch_directory("shearer-smoother-") as tmp:  # removed on a signal too
            # per chunk: (start, first, checkpoint or the kept store, gating runs)
            segs: list[list[tuple[int, bool, Path | dict[str, np.ndarray], np.ndarray]]] = []
            filtered: list[Path] = []
            total = 2.0 * n_chunks
            for c in range(n_chunks):
                prob = chunk_at(c)
                out = self._new_output(prob)
                segs.append([])
                for a in range(prob.k0, prob.k1, seg):
                    b = min(a + seg, prob.k1)
                    kept: Path | dict[str, np.ndarray]
                    if a >= retain_from:
                        kept = _empty_store(self.n, self.n_f, b - a)
                    else:
                        kept = Path(tmp) / f"ckpt{c}-{a}.npy"
                        np.save(kept, np.concatenate([self.xs[None, :], self.P]))
                    segs[c].append((a, self.first, kept, self.gate_run.copy()))
                    self._run(prob, a, b, out, kept if isinstance(kept, dict) else None,
                              self.first)
                    self.first = False
                fpath = Path(tmp) / f"filtered{c}.npz"
                _save_output(fpath, out)
                filtered.append(fpath)
                if progress:
                    progress(c + 1, total)
            lam = np.zeros(self.n)
            Lam = np.zeros((self.n, self.n))
            store = _empty_store(self.n, self.n_f, seg)
            gated_forward = self.gated_count.copy()
            gate_run_forward = self.gate_run.copy()
            for c in range(n_chunks - 1, -1, -1):
                filt = _load_output(filtered[c])
                # nis, rows and gated as filtered: the filter run again from a
                # checkpoint repeats the forward pass exactly
                smoothed = ChunkOutput(filt.k0, filt.k1, np.zeros_like(filt.forces),
                                       np.zeros_like(filt.sigma), filt.nis.copy(),
                                       filt.rows.copy(), filt.gated.copy(),
                                       filt.face_m.copy(), filt.drum_theta.copy())
                again: tuple[Problem, ChunkOutput] | None = None  # to filter again
                for a, first, kept, gate_run in reversed(segs[c]):
                    b = min(a + seg, filt.k1)
                    if isinstance(kept, dict):
                        st = kept
                    else:
                        if again is None:
                            prob = chunk_at(c)
                            again = (prob, self._new_output(prob))
                        ck = np.load(kept)
                        self.xs, self.P = ck[0].copy(), ck[1:].copy()
                        self.gate_run[:] = gate_run
                        self._run(again[0], a, b, again[1], store, first)
                        st = store
                    K.run_backward(b - a, a - filt.k0, lam, Lam, self.d, self.force_of,
                                   st["x"], st["hP"], st["top"], st["W"], st["Hw"], st["e"],
                                   st["m"], st["hf"], smoothed.forces, smoothed.sigma)
                if progress:
                    progress(2 * n_chunks - c, total)
                yield filt, smoothed
            self.gated_count[:] = gated_forward
            self.gate_run[:] = gate_run_forward


def with_pick_lines(design: ShapingDesign, noise: EkfNoise,
                    params: ShearerParams) -> ShapingDesign:
    """``design`` with the drum's pick orders (:func:`model.lacing.pick_orders`) added to
    the forces of :attr:`EkfNoise.pick_lines`, where it does not hold them already."""
    if not any(noise.pick_lines):
        return design
    extra = pick_orders(params.drum)
    orders = tuple(o + tuple(k for k in extra if k not in o) if on else o
                   for o, on in zip(design.orders, noise.pick_lines, strict=True))
    return ShapingDesign(design.name, orders)


def _empty_store(n: int, n_f: int, length: int = 1) -> dict[str, np.ndarray]:
    """What :func:`estimator._kernels.run_backward` needs of each step of a segment.

    Not zeroed: :func:`estimator._kernels.run_filter` writes every entry the backward
    pass reads (``W``, ``Hw`` and ``e`` up to the step's ``m`` rows), and a kept store
    holds ~50 kB a step (zeroing it is work: memory the process reuses is not fresh).
    """
    return {
        "x": np.empty((length, n)), "hP": np.empty((length, 8, n)),
        "top": np.empty((length, N_STATE, n)), "W": np.empty((length, MAX_ROWS, n)),
        "Hw": np.empty((length, MAX_ROWS, n)),
        "e": np.empty((length, MAX_ROWS)), "m": np.empty(length, dtype=np.int64),
        "hf": np.empty((length, n_f)),
    }


def _store_bytes(n: int, n_f: int) -> int:
    """Bytes of :func:`_empty_store` per step."""
    return sum(a.nbytes for a in _empty_store(n, n_f).values())


def _save_output(path: Path, out: ChunkOutput) -> None:
    np.savez(path, k0=out.k0, k1=out.k1, forces=out.forces, sigma=out.sigma, nis=out.nis,
             rows=out.rows, gated=out.gated, face_m=out.face_m, drum_theta=out.drum_theta)


def _load_output(path: Path) -> ChunkOutput:
    z = np.load(path)
    return ChunkOutput(int(z["k0"]), int(z["k1"]), z["forces"], z["sigma"], z["nis"],
                       z["rows"], z["gated"], z["face_m"], z["drum_theta"])


FORCE_COLUMNS = FORCE_NAMES
