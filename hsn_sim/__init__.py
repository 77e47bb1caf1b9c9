"""hsn_sim: hierarchical style-based motion synthesis, tracked by a physically simulated humanoid."""

__version__ = "0.1.0"
