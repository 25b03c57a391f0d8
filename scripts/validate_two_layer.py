"""Water under air at rest, density ratio 1000, for 2 s: the interface stays flat, the spurious
speeds stay small, no particle crosses the interface, and the phase masses are exact.

    python scripts/validate_two_layer.py                 # configs/two_layer.yaml as shipped (dx = 5 mm)
    python scripts/validate_two_layer.py --dx 0.01       # coarser

Measures at every output: the interface height (highest water particle in bins of 2 dx) and its
spread (max - min over the bins), the largest speed over c0 per phase, and the particles on the
wrong side of the interface by more than dx. Writes the two_layer section of docs/validation.md
and docs/images/two_layer.png (--doc and --images move them; --no-doc prints the section only).
"""
from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from _common import doc_options, images_link, positive  # noqa: E402
from sph_taichi.analysis import interface_heights, mixed_particles, write_doc_section  # noqa: E402

INTRO = "# Validation\n\nMeasured by the scripts named in each section; every number comes from their runs.\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dx", type=positive(float), default=None, help="particle spacing (default: the config's)")
    ap.add_argument("--t-end", type=positive(float), default=2.0, help="simulated seconds (default 2)")
    doc_options(ap)
    args = ap.parse_args(argv)
    from sph_taichi.config import load_scene
    from sph_taichi.simulation import Simulation

    overrides = [f"numerics.t_end={args.t_end}", "output.interval=0.02"]
    if args.dx:
        overrides.append(f"numerics.dx={args.dx}")
    scene = load_scene(ROOT / "configs" / "two_layer.yaml", overrides)
    sim = Simulation(scene)
    rows = []

    def observe(s, snap):
        dx, c0 = s.params.dx, s.params.c0
        _, tops = interface_heights(snap, dx, heavy=0, x_range=(0.0, 0.4))
        fluid = snap["kind"] == 0
        speed = np.linalg.norm(snap["v"], axis=1)
        rows.append((s.t, (tops.max() - tops.min()) / dx, float(tops.mean()) + 0.5 * dx,  # + the particle's extent
                     speed[fluid & (snap["phase"] == 0)].max() / c0, speed[fluid & (snap["phase"] == 1)].max() / c0,
                     mixed_particles(snap, 0.2, dx)))

    t0 = time.perf_counter()
    summary = sim.run(progress=False, observers=(observe,))
    wall = time.perf_counter() - t0
    a = np.array(rows)
    dx, c0 = sim.params.dx, sim.params.c0

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axs = plt.subplots(1, 2, figsize=(9, 3.4))
    axs[0].plot(a[:, 0], a[:, 1], label="spread (max - min) / dx")
    axs[0].plot(a[:, 0], (a[:, 2] - 0.2) / dx, label="(mean height - 0.2 m) / dx")
    axs[0].axhline(0.5, color="r", ls=":", lw=0.8, label="half a spacing")
    axs[0].set_xlabel("t [s]")
    axs[0].legend(fontsize=7)
    axs[1].semilogy(a[:, 0], a[:, 3], label="water")
    axs[1].semilogy(a[:, 0], a[:, 4], label="air")
    axs[1].axhline(0.01, color="r", ls=":", lw=0.8, label="1 % of c0")
    axs[1].set_xlabel("t [s]")
    axs[1].set_ylabel("largest speed / c0")
    axs[1].legend(fontsize=7)
    for ax in axs:
        ax.grid(alpha=0.3)
    fig.tight_layout()
    if not args.no_doc:
        args.images.mkdir(parents=True, exist_ok=True)
        fig.savefig(args.images / "two_layer.png", dpi=90)
    plt.close(fig)

    masses = summary["final"]["mass"]
    exact = ", ".join(f"{k} {'exact' if v['exact'] else 'changed'}" for k, v in masses.items())
    late = a[:, 0] >= 0.5

    def worst(col, fmt, scale=1.0, of=None):
        """The largest value of a column over the run and after t = 0.5 s, formatted."""
        v = np.abs(a[:, col] - of) if of is not None else a[:, col]
        tail = format(v[late].max() / scale, fmt) if late.any() else "-"
        return f"{format(v.max() / scale, fmt)} | {tail}"

    cmd = shlex.join(["python", "scripts/validate_two_layer.py", *(sys.argv[1:] if argv is None else map(str, argv))])
    text = f"""## Two-layer tank at rest, 1000:1

Command: `{cmd}` ({time.strftime('%Y-%m-%d')}).
`configs/two_layer.yaml` (water 0.2 m under air 0.2 m in a 0.4 m tank, dx = {dx:g} m,
{summary['n_particles']:,} particles, hu_adams momentum with the light mass modification and
density diffusion 0.1), {summary['status']} to t = {summary['t']:g} s in {wall:.0f} s
({summary['steps']} steps). Interface height: the highest water particle in bins of 2 dx, plus
dx/2 for its extent.

| quantity | over the run | after t = 0.5 s | bound |
|---|---|---|---|
| interface spread / dx | {worst(1, '.2f')} | 0.5 |
| mean interface height - 0.2 m, in dx | {worst(2, '.2f', dx, 0.2)} | |
| largest water speed / c0 | {worst(3, '.2e')} | 1e-2 |
| largest air speed / c0 | {worst(4, '.2e')} | 1e-2 |
| particles across the interface (by more than dx) | {worst(5, '.0f')} | 0 |

Phase masses at the end: {exact}. c0 = {c0:.3g} m/s.

![two-layer tank]({images_link(args)}/two_layer.png)
"""
    print(text)
    if not args.no_doc:
        print(f"updated {write_doc_section(args.doc, 'two_layer', text, INTRO)} (section two_layer)")
    return 0 if summary["status"] == "ok" else 3


if __name__ == "__main__":
    from _common import run_main

    raise SystemExit(run_main(main))
