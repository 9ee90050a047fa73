"""Post-processing of recorded runs: spectra of span forces, torque ripple (thesis Figs. 33-34)."""
from .spectra import SpanSpectrum, order_amplitude, span_force_spectrum, torque_ripple

__all__ = ["SpanSpectrum", "span_force_spectrum", "order_amplitude", "torque_ripple"]
