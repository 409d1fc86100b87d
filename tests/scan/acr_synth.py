"""Generated ACR series for the tests (the generator lives in mrlab.scan.acr.synth)."""

from mrlab.scan.acr.synth import SPACING_MM, acr_series, rice_mean

__all__ = ["SPACING_MM", "acr_series", "rice_mean"]
