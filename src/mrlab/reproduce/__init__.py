"""Reproduction of the paper's figures on the simulator: every protocol at the paper's
line lengths on Monte Carlo draws of the physical parameters, each figure as a
distribution beside the paper's value and its agreement band (`reproduce`)."""

from mrlab.reproduce.montecarlo import PAPER_LENGTHS_FT, distribution
from mrlab.reproduce.report import render_html, reproduce, summarise

__all__ = ["PAPER_LENGTHS_FT", "distribution", "render_html", "reproduce", "summarise"]
