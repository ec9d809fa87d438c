"""The mill report's figures: a coil along its length, the noise transfer, the force step."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from orchestrator.mill import stand as mill  # noqa: E402
from orchestrator.studies.mill_compare import plot_coil  # noqa: E402


def along_coil(columns: dict, coil, path) -> Path:
    """Thickness, porosity and force along the coil, one line per labelled run."""
    return plot_coil(columns, coil, path, f"{coil.name}, realistic sensors (seed 1): "
                                          "thickness, porosity and force along the coil")


def _transfer(noise, response, dt: float):
    """``(frequencies [Hz], |H|)``: the gain from ``noise`` to ``response`` from their Welch
    spectra (``response`` driven by ``noise`` alone)."""
    from scipy.signal import welch

    n = max(16, min(len(noise) // 6, 8192))   # about a dozen averaged segments
    f, p_n = welch(noise, fs=1.0 / dt, nperseg=n)
    _, p_r = welch(response, fs=1.0 / dt, nperseg=n)
    keep = (f > 0) & (p_n > 0)
    return f[keep], np.sqrt(p_r[keep] / p_n[keep])


def noise_transfer(columns: dict, coil, t_from: float, path) -> tuple[Path, dict]:
    """The spectra of the thickness the gauge's and the load cell's noise leave in the gap,
    against the spectra of that noise; ``(path, {"gauge": largest gain, "load cell": ...})``.

    The runs are the same coil without disturbances, so the ideal run's thickness is the part
    every run shares; what a noisy run adds to it is the noise's doing.
    """
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True, sharey=True)
    gains = {}
    ideal = columns[("adaptive", "ideal")]
    t = ideal["time"]
    inside = (t >= t_from) & (t < coil.t_change)
    dt = float(t[1] - t[0])
    for ax, label in zip(axes, ("thickness gauge", "load cell")):
        run = columns[("adaptive", label)]
        response = (run["stand.h"] - ideal["stand.h"])[inside]
        if label == "thickness gauge":
            noise = (run["stand.h_gauge_m"] - run["stand.h_gauge"])[inside]
        else:  # the load cell's noise as the gaugemeter reads it: F/M
            noise = (run["stand.F_m"] - run["stand.F"])[inside] / coil.mill["M"]
        f, gain = _transfer(noise - noise.mean(), response - response.mean(), dt)
        gains[label] = float(gain.max())
        ax.loglog(f, gain, lw=0.9)
        ax.axhline(1.0, color="k", lw=0.7, ls="--")
        ax.set_xlabel("frequency [Hz]")
        ax.set_title(f"{label} noise -> exit thickness")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("gain |H| (1 = passed on in full)")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path), gains


def force_step(fmu_dir, coil, folder: Path):
    """The force loop's response to a +5 % set-point step at 0.5 s on the quiet coil with
    realistic sensors; ``(figures, path)``."""
    quiet = coil.quiet().with_options(sensors="realistic")
    s = mill.setup(quiet)
    system = mill.stand_system(fmu_dir, quiet, "force", mill.Options(seed=1))
    result = system.run(2.0, quiet.step_size, inputs={"stand.v_strip": quiet.speed[0][1],
                                                      "force.F_ref": s["F"]},
                        events=[(0.5, "force.F_ref", 1.05 * s["F"])],
                        order=mill.order_of(system), progress=False)
    t, F = result.time, result["stand.F"]
    target = 1.05 * s["F"]
    after = t >= 0.5
    outside = np.nonzero(np.abs(F[after] - target) > 0.005 * s["F"])[0]
    settle = float(t[after][outside[-1] + 1] - 0.5) if len(outside) else 0.0
    overshoot = max(0.0, float(np.max(F[after]) - target) / s["F"] * 100)
    fig, ax = plt.subplots(figsize=(8, 3.5), constrained_layout=True)
    ax.plot(t, 1e-3 * result["stand.F_m"], lw=0.4, alpha=0.5, label="load cell F_m")
    ax.plot(t, 1e-3 * F, label="roll force F")
    ax.plot(t, 1e-3 * result["force.F_d"], "k--", lw=1, label="shaped set-point F_d")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("force [kN]")
    ax.grid(True, alpha=0.3)
    ax.legend()
    path = Path(folder) / "mill-force-step.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return {"settle_0.5pct_s": settle, "overshoot_pct": overshoot}, path
