"""Scene-referred light from a webcam: how close the proof gets to the truth (docs/model.md,
"Light model").

    .venv/bin/python benchmarks/light_recovery.py [--quick] [--out DIR]

For each of the four CC0 room / studio panoramas of profiles/environments/ (``PANORAMAS`` in
tests/virtual_webcam.py: studio softboxes, studio bulbs, hotel room with window, courtyard), the
virtual webcam (tests/virtual_webcam.py) makes a 640 × 480 view at 60° across, mean-metered to
18 % grey, with sensor noise, clipping, sRGB encoding and JPEG. The example card
(examples/card.tif) is proofed from each eye (the README's three, left / centre / right) lit by:

(a) ``truth``    the unclipped linear frame (scene-referred, what the sensor would record
                 without a top code);
(b) ``8bit``     the 8-bit frame as inkproof used it before (display-referred, clipped);
(c) ``recover``  the 8-bit frame with the clipped light reinstated (``light.recover_frame``);
(d) ``bracket``  three frames at −8, −4, 0 stops (same response, own noise) merged by OpenCV's
                 Debevec calibration and merge (``light.merge_bracket``).

Printed: CIEDE2000 mean and p95 of (b), (c), (d) against (a) over the card's metallic pixels,
per panorama and eye, after the proof's own clamp and encode (the same ``render.finish``);
the targets (c) mean ≤ 2.0, p95 ≤ 5.0 and (d) mean ≤ 1.0, p95 ≤ 3.0. Also the dominant recovered
light's gain beside the truth's (its clipped region's mean radiance over the clip level). Writes
``DIR/light_recovery.csv`` and ``DIR/light_recovery.png`` (ΔE00 per case, and recovered vs true
gain) and prints one JSON object as the last line. The cube is built at the face size
``inkproof proof`` picks for the card. ``--quick``: the centre eye only; under a minute on 2 cores.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from _common import require_matplotlib  # noqa: E402  (benchmarks/_common.py)
import virtual_webcam as vw  # noqa: E402  (tests/virtual_webcam.py)

from inkproof import render  # noqa: E402
from inkproof.color import icc  # noqa: E402
from inkproof.gloss import light as lightmod  # noqa: E402
from inkproof.gloss.environment import environment_from_frame  # noqa: E402
from inkproof.gloss.reference import delta_e00  # noqa: E402
from inkproof.io import read_job  # noqa: E402

#: The README's eyes (mm, screen frame).
EYES = {"left": (-150.0, 80.0, 500.0), "centre": (0.0, 0.0, 500.0), "right": (150.0, 80.0, 500.0)}
CASES = ("8bit", "recover", "bracket")
TARGETS = {"recover": (2.0, 5.0), "bracket": (1.0, 3.0)}


def card_lab(static, environment, eye) -> np.ndarray:
    """CIELAB D50 of the card's metallic pixels as displayed (render_view + render.finish)."""
    rgb = render.finish(static, render.render_view(static, environment, eye))
    display = static.settings.display
    linear = icc.transfer_decode(rgb.reshape(-1, 3)[static.gloss.index], display)
    xyz = linear @ np.linalg.inv(icc.display_from_xyz_d50(display)).T
    return icc.xyz_to_lab(xyz.astype(np.float32))


def true_gain(shot: vw.Shot, estimate: lightmod.ClippedLight | None) -> float:
    """Mean true radiance (brightest channel) over the clip level, weighted by the clipped weight
    (smallest channel) over the estimate's box: the gain that would be right there on average."""
    if estimate is None:
        return 1.0
    x0, y0, x1, y1 = estimate.box_px
    frame = np.ascontiguousarray(shot.frame_bgr[y0:y1, x0:x1])
    w = lightmod.clipped_weight(lightmod.frame_to_rgb_linear(frame).min(axis=2))
    truth = shot.rgb_linear[y0:y1, x0:x1].max(axis=2)
    if not w.sum() > 0:
        return 1.0
    return float((w * truth).sum() / w.sum() / lightmod.CLIP_FULL)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="centre eye only (< 1 min)")
    parser.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    args = parser.parse_args(argv)
    require_matplotlib(__file__)
    args.out.mkdir(parents=True, exist_ok=True)
    console, err = Console(), Console(stderr=True)
    eyes = {"centre": EYES["centre"]} if args.quick else EYES

    static = render.prepare(read_job(ROOT / "examples" / "card.tif"))
    face = render.face_size_for(static.gloss)  # as `inkproof proof` builds it for this card
    rows: list[dict] = []
    gains: dict[str, dict] = {}
    t0 = time.perf_counter()
    progress = Progress(TextColumn("{task.description}"), BarColumn(),
                        TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(), console=err)
    with progress:
        task = progress.add_task("panoramas × eyes", total=len(vw.PANORAMAS) * (1 + len(eyes)))
        for name in vw.PANORAMAS:
            view, shot = vw.panorama_shot(name)
            frames, times = vw.bracket(view)
            lights = lightmod.estimate_clipped_lights(shot.frame_bgr)
            estimate = lights[0] if lights else None
            envs = {
                "truth": environment_from_frame(np.ascontiguousarray(shot.rgb_linear[..., ::-1]),
                                                face_size=face),
                "8bit": environment_from_frame(shot.frame_bgr, face_size=face),
                "recover": environment_from_frame(lightmod.recover_frame(shot.frame_bgr, lights),
                                                  face_size=face),
                "bracket": environment_from_frame(lightmod.merge_bracket(frames, times, reference=int(np.argmax(times))),
                                                  face_size=face),
            }
            gains[name] = {"recovered": round(estimate.gain if estimate else 1.0, 3),
                           "true": round(true_gain(shot, estimate), 3),
                           "falloff_stops_per_px": round(estimate.falloff_stops_per_px if estimate else 0.0, 4),
                           "lights": len(lights),
                           "clipped_share": round(shot.clipped_share, 4)}
            progress.advance(task)
            for eye_name, eye in eyes.items():
                truth = card_lab(static, envs["truth"], eye)
                row = {"panorama": name, "eye": eye_name}
                for case in CASES:
                    de = delta_e00(card_lab(static, envs[case], eye), truth)
                    row[f"{case}_mean"] = float(de.mean())
                    row[f"{case}_p95"] = float(np.percentile(de, 95))
                rows.append(row)
                progress.advance(task)
    seconds = time.perf_counter() - t0

    table = Table(title=f"ΔE00 against the unclipped frame, metallic pixels of the card (cube {face}²)")
    for col in ("panorama", "eye", *(f"{c} mean / p95" for c in CASES), "gain rec / true"):
        table.add_column(col, justify="left" if col in ("panorama", "eye") else "right")
    for row in rows:
        g = gains[row["panorama"]]
        table.add_row(row["panorama"], row["eye"],
                      *(f"{row[f'{c}_mean']:.2f} / {row[f'{c}_p95']:.2f}" for c in CASES),
                      f"{g['recovered']:.2f} / {g['true']:.2f}")
    console.print(table)

    with open(args.out / "light_recovery.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    _chart(rows, gains, args.out / "light_recovery.png")

    summary = {}
    for case in CASES:
        means = [r[f"{case}_mean"] for r in rows]
        p95s = [r[f"{case}_p95"] for r in rows]
        summary[case] = {"de00_mean_worst": round(max(means), 3), "de00_p95_worst": round(max(p95s), 3),
                         "de00_mean_avg": round(float(np.mean(means)), 3)}
        if case in TARGETS:
            summary[case]["meets_target"] = bool(max(means) <= TARGETS[case][0]
                                                 and max(p95s) <= TARGETS[case][1])
    result = {"benchmark": "light_recovery", "quick": args.quick, "cube_face": face, "seconds": round(seconds, 1),
              "targets": {k: {"mean": v[0], "p95": v[1]} for k, v in TARGETS.items()},
              "summary": summary, "gains": gains,
              "per_view": [{k: (round(v, 3) if isinstance(v, float) else v) for k, v in r.items()} for r in rows]}
    print(json.dumps(result))
    return 0


def _chart(rows, gains, path: Path) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.5), gridspec_kw={"width_ratios": [3, 1]})
    labels = [f"{r['panorama']}\n{r['eye']}" for r in rows]
    x = np.arange(len(rows))
    for i, (case, colour) in enumerate(zip(CASES, ("#999999", "#d08c00", "#2060c0"))):
        ax.bar(x + (i - 1) * 0.27, [r[f"{case}_mean"] for r in rows], 0.27, color=colour,
               label={"8bit": "(b) 8-bit frame", "recover": "(c) single-frame recovery",
                      "bracket": "(d) 3-exposure bracket"}[case])
        ax.scatter(x + (i - 1) * 0.27, [r[f"{case}_p95"] for r in rows], color=colour, marker="_", s=120)
    for case, (mean, p95) in TARGETS.items():
        ax.axhline(mean, ls="--", lw=0.8, color="#d08c00" if case == "recover" else "#2060c0")
    ax.set_xticks(x, [label.replace("_", " ") for label in labels], fontsize=7)
    ax.set_ylabel("ΔE00 vs unclipped frame (bar: mean, tick: p95)")
    ax.set_yscale("symlog", linthresh=1)
    ax.legend(fontsize=8)
    names = list(gains)
    true = [gains[n]["true"] for n in names]
    rec = [gains[n]["recovered"] for n in names]
    bx.loglog(true, rec, "o", color="#d08c00")
    lim = [1, max(true + rec) * 1.5]
    bx.plot(lim, lim, color="#999999", lw=0.8)
    for n, t, r in zip(names, true, rec):
        bx.annotate(n, (t, r), fontsize=7)
    bx.set_xlabel("true gain of the clipped region")
    bx.set_ylabel("recovered gain")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())
