"""``python -m runner campaign FILE [--scheduler ADDRESS] [--workers N] [--out DIR]``: the options.

What the command does: ``runner.campaign.session``. Exit status 0 (the campaign completed,
whatever its pass rate), 2 (a bad campaign file or option: one line ``error: ...``), 130 (Ctrl-C:
one line; finished runs stay stored and the same command computes only the missing ones).
"""

from __future__ import annotations

import argparse


def setup_parser(p: argparse.ArgumentParser) -> None:
    """The campaign command's options (``--fmu-dir`` and ``--no-build`` are added by the cli).

    Imports nothing heavy: the command line builds every sub-command's parser at start-up."""
    p.add_argument("campaign", metavar="FILE",
                   help="bundled campaign name (robustness, monte_carlo) or path of a campaign .toml file")
    p.add_argument("--out", default=None, metavar="DIR",
                   help="results directory (default: results/campaigns/<name>): runs/, runs.parquet|csv, report.md")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes of the local cluster (default: the number of cores)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="run on the existing Dask cluster at tcp://HOST:PORT or tls://HOST:PORT instead")
    p.add_argument("--tls-ca-file", default=None, metavar="FILE", help="TLS: the CA certificate (PEM)")
    p.add_argument("--tls-cert", default=None, metavar="FILE", help="TLS: this client's certificate (PEM)")
    p.add_argument("--tls-key", default=None, metavar="FILE", help="TLS: this client's private key (PEM)")
    p.add_argument("--connect-timeout", type=float, default=10.0, metavar="S",
                   help="how long to try to reach --scheduler (default: 10 s)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--progress", action="store_true", default=None,
                   help="show the progress bar even if stderr is not a terminal")
    g.add_argument("--no-progress", action="store_false", dest="progress", help="never show the progress bar")


def command(args: argparse.Namespace) -> int:
    """The campaign command (``runner.campaign.session.run_campaign``)."""
    from .session import run_campaign
    return run_campaign(args)
