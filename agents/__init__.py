"""Agents layer: the ``flexcapture`` command line (simulation, baseline, training, evaluation)."""
