"""A touch sweep's pair of policies, shared by touch_control.py and contact_behaviour.py: the
command line naming the sweep and its two variants, and their FINISHED trials."""

from __future__ import annotations

import argparse

import pandas as pd
from mlflow.tracking import MlflowClient

from wam.report.collect import collect_sweep, resolve_sweep


def pair_parser(doc: str | None) -> argparse.ArgumentParser:
    """sweep, --tracking-uri, --touch (the variant with touch) and --vision (its vision-only twin)."""
    ap = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("sweep", help="the sweep file (its name and experiment are read)")
    ap.add_argument("--tracking-uri", default="sqlite:///mlflow.db")
    ap.add_argument("--touch", default="vita_vt", help="the variant with touch")
    ap.add_argument("--vision", default="vita", help="its vision-only twin")
    return ap


def finished_pair(client: MlflowClient, args: argparse.Namespace) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(every trial of the sweep, its FINISHED trials of the two variants)."""
    trials = collect_sweep(client, resolve_sweep(args.sweep)).trials
    return trials, trials[(trials["status"] == "FINISHED") & trials["variant"].isin([args.touch, args.vision])]
