"""Saving and loading the generator's networks: one file per model, tagged with its kind and version."""

from __future__ import annotations

from pathlib import Path

import torch


def save_model(path: str | Path, kind: str, version: int, **content) -> None:
    torch.save({"kind": kind, "model_version": version, **content}, path)


def load_model(path: str | Path, kind: str, version: int | tuple[int, ...], what: str) -> dict:
    """The saved dict, after checking that ``path`` holds a ``kind`` model of this ``version`` (or of one
    of these versions; ``what`` names it in errors, e.g. "style model")."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # a corrupt or foreign file can raise almost anything
        raise ValueError(f"{path}: not a hsn_sim {what} ({type(exc).__name__}: {exc})") from None
    if not isinstance(blob, dict) or blob.get("kind") != kind:
        raise ValueError(f"{path}: not a hsn_sim {what}")
    versions = (version,) if isinstance(version, int) else tuple(version)
    if blob.get("model_version") not in versions:
        needs = f"version {versions[0]}" if len(versions) == 1 else "version " + " or ".join(map(str, versions))
        raise ValueError(f"{path}: {what} version {blob.get('model_version')}, this hsn_sim needs {needs}; retrain it")
    return blob
