"""Post-processing of recorded runs: polygonal action (thesis Figs. 30-34), spectra, torque ripple.

``load_run`` reads a run (``.npz``; ``.rrd`` through the telemetry package);
``analyze`` gives its polygonal frequency (counted pitch passings), span
vibration at chosen points and following single elements, band-power
amplitudes at orders 1 and 2, moving-string span modes, torque ripple and the
landing of entering pins beside the static model.  ``study.run_point`` runs the
V8 operating point of one variant.
"""
from .io import Run, RunReadError, load_run
from .polygonal import Analysis, Geometry, analyze, band_amplitude, polygonal_frequency, spectrum, torque_ripple
from ..spectra import SpanSpectrum, order_amplitude, span_force_spectrum

__all__ = ["Run", "RunReadError", "load_run", "Analysis", "Geometry", "analyze", "band_amplitude",
           "polygonal_frequency", "spectrum", "torque_ripple", "SpanSpectrum", "span_force_spectrum",
           "order_amplitude"]
