"""``dock-render RUN``: offscreen MuJoCo snapshots of a run (like the paper's Fig. 2/3 (a)-(d)), optionally a GIF.

Writes ``RUN/render/snapshot_a.png`` ... one per time, ``RUN/render/snapshots.png`` (all of them side by side,
labelled) and with ``--gif`` ``RUN/render/run.gif``. Headless: MUJOCO_GL defaults to ``egl`` (set
``MUJOCO_GL=osmesa`` to use OSMesa instead). ``--viewer`` replays the run in MuJoCo's passive viewer (needs a display).
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import string
import sys
from pathlib import Path
from typing import Sequence

from dockconfig.loader import merge

DEFAULT_CONFIG = Path(__file__).resolve().parents[2] / "configs" / "paper.toml"
RUN_CONFIG_FILE = "run_config.json"   # written by experiments.run_folder.write_run_config: {"config", "overrides",
#                                        "sitl_overrides" (optional)}

log = logging.getLogger("dock-render")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dock-render", description=__doc__.split("\n")[0].strip("`"))
    p.add_argument("run", type=Path, help="run folder (holds sitl/truth.npz)")
    p.add_argument("--times", type=float, nargs="+", default=None,
                   help="SITL times to snapshot, s (default: 4 evenly from OFFBOARD entry to capture)")
    p.add_argument("--config", type=Path, default=None,
                   help="config the run used (default: RUN/run_config.json's, else configs/paper.toml)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: RUN/render)")
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=400)
    p.add_argument("--gif", action="store_true", help="also write run.gif of the manoeuvre")
    p.add_argument("--gif-fps", type=float, default=10.0)
    p.add_argument("--viewer", action="store_true", help="replay in MuJoCo's passive viewer instead (needs a display)")
    p.add_argument("--log-level", default="WARNING")
    return p


def _run_config(run: Path, explicit: Path | None) -> tuple[Path, dict]:
    meta_path = run / RUN_CONFIG_FILE
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    # the simulated world is the shared overrides with the plant-only ones on top (a mismatch campaign's case)
    overrides = merge(dict(meta.get("overrides") or {}), dict(meta.get("sitl_overrides") or {}))
    if explicit is not None:
        return explicit, overrides
    if meta.get("config"):
        return Path(meta["config"]), overrides
    log.warning("%s: no %s; assuming %s", run, RUN_CONFIG_FILE, DEFAULT_CONFIG)
    return DEFAULT_CONFIG, {}


def _labelled_strip(frames, labels):
    """Frames side by side in one row (two rows for four), each with its label burnt in."""
    import numpy as np
    from PIL import Image, ImageDraw

    tiles = []
    for frame, label in zip(frames, labels):
        img = Image.fromarray(frame)
        ImageDraw.Draw(img).text((10, 8), label, fill=(0, 0, 0))
        tiles.append(np.asarray(img))
    cols = 2 if len(tiles) == 4 else len(tiles)
    rows = [np.hstack(tiles[i:i + cols] + [np.zeros_like(tiles[0])] * (cols - len(tiles[i:i + cols])))
            for i in range(0, len(tiles), cols)]
    return Image.fromarray(np.vstack(rows))


def _viewer(cfg, poses) -> int:
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        print("dock-render: --viewer needs a display (DISPLAY is not set); render offscreen without it",
              file=sys.stderr)
        return 2
    from sitl.tools.render import replay_in_viewer

    replay_in_viewer(cfg, poses)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format="%(levelname)s %(name)s: %(message)s")
    from sitl.tools.render import RenderError, TruthPoses, default_view, render_snapshots  # sets MUJOCO_GL first

    from sitl.config import SitlConfigError, load_sitl_config

    try:
        config, overrides = _run_config(args.run, args.config)
        cfg = load_sitl_config(config, overrides or None)
        poses = TruthPoses.load(args.run / "sitl" / "truth.npz")
    except (SitlConfigError, RenderError, json.JSONDecodeError) as exc:
        print(f"dock-render: {exc}", file=sys.stderr)
        return 2
    if args.viewer:
        return _viewer(cfg, poses)
    times = args.times if args.times else poses.snapshot_times(4).tolist()
    out = args.out or args.run / "render"
    out.mkdir(parents=True, exist_ok=True)
    view = default_view(cfg, poses)
    try:
        frames = render_snapshots(cfg, poses, times, args.width, args.height, view)
    except RenderError as exc:
        print(f"dock-render: {exc}", file=sys.stderr)
        return 3
    from PIL import Image

    t0 = poses.offboard_start_s if poses.offboard_start_s is not None else float(poses.t[0])
    letters = string.ascii_lowercase
    labels = [f"({letters[i % 26]}) t = {t - t0:+.2f} s from OFFBOARD entry" for i, t in enumerate(times)]
    for i, frame in enumerate(frames):
        path = out / f"snapshot_{letters[i % 26]}.png"
        Image.fromarray(frame).save(path, optimize=True)
        print(f"snapshot: {path} ({labels[i]})")
    strip = out / "snapshots.png"
    _labelled_strip(frames, labels).save(strip, optimize=True)
    print(f"snapshots: {strip}")
    if args.gif:
        import numpy as np

        end = poses.capture_time_s + 1.0 if poses.capture_time_s is not None else float(poses.t[-1])
        gif_times = np.arange(t0, min(end, float(poses.t[-1])) + 1e-9, 1.0 / args.gif_fps)
        gif_frames = render_snapshots(cfg, poses, gif_times, args.width // 2 * 2, args.height // 2 * 2, view)
        images = [Image.fromarray(f).quantize(colors=128) for f in gif_frames]
        gif = out / "run.gif"
        images[0].save(gif, save_all=True, append_images=images[1:], duration=int(1000 / args.gif_fps), loop=0)
        print(f"gif: {gif} ({len(images)} frames)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
