"""``python -m cosim campaign``: a robustness campaign (:mod:`cosim.campaign.cli`)."""

from __future__ import annotations

import argparse

HELP = "robustness campaign over perturbed parameters (docs/campaigns.md)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """:func:`cosim.campaign.cli.add_arguments`."""
    from ..campaign.cli import add_arguments as campaign_arguments

    campaign_arguments(parser)


def main(args: argparse.Namespace) -> int:
    """:func:`cosim.campaign.cli.main`."""
    from ..campaign.cli import main as campaign_main

    return campaign_main(args)
