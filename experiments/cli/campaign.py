"""`dock-campaign CAMPAIGN`: seeded lockstep trials in parallel; CSV, a table beside the paper, figures."""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dock-campaign", description=__doc__)
    parser.add_argument("campaign", type=Path, help="campaign TOML (e.g. configs/campaigns/wind_table.toml)")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default: runs/<campaign name>)")
    parser.add_argument("--workers", type=int, default=None, help="local worker processes (default: CPU count)")
    parser.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:8786): run there")
    parser.add_argument("--trials", type=int, default=None, help="trials per case (default: the campaign's)")
    parser.add_argument("--no-figures", action="store_true")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    from experiments.campaign import CampaignError, load_campaign, markdown_table, run_campaign

    try:
        camp = load_campaign(args.campaign)
    except CampaignError as exc:
        sys.stderr.write(f"campaign error:\n{exc}\n")
        return 2
    out = args.out or Path("runs") / camp.spec.name
    rows, summaries, wall = run_campaign(
        camp, out, workers=args.workers, scheduler=args.scheduler, trials=args.trials,
        progress=not args.quiet, figures=not args.no_figures,
    )
    sys.stdout.write(markdown_table(camp, summaries))
    rtf = [r["real_time_factor"] for r in rows]
    sim = sum(r["sim_time_s"] for r in rows)
    sys.stdout.write(
        f"\n{len(rows)} trials in {wall:.1f} s wall ({sim:.0f} s simulated); per-trial real-time factor "
        f"median {sorted(rtf)[len(rtf) // 2]:.1f}x\nresults: {out.resolve()}\n"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
