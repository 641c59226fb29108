"""gcmp: dataset and training toolkit for the Goal-Conditioned Multimodal Perceptor (RoboMP2)."""

__version__ = "0.1.0"
