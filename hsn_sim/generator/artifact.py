"""Saving and loading the generator's networks: one file per model, tagged with its kind and version."""

from __future__ import annotations

from pathlib import Path

import torch


def save_model(path: str | Path, kind: str, version: int, **content) -> None:
    torch.save({"kind": kind, "model_version": version, **content}, path)


def load_model(path: str | Path, kind: str, version: int, what: str) -> dict:
    """The saved dict, after checking that ``path`` holds a ``kind`` model of this ``version``
    (``what`` names it in errors, e.g. "style model")."""
    try:
        blob = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as exc:  # a corrupt or foreign file can raise almost anything
        raise ValueError(f"{path}: not a hsn_sim {what} ({type(exc).__name__}: {exc})") from None
    if not isinstance(blob, dict) or blob.get("kind") != kind:
        raise ValueError(f"{path}: not a hsn_sim {what}")
    if blob.get("model_version") != version:
        raise ValueError(f"{path}: {what} version {blob.get('model_version')}, this hsn_sim needs version {version}; retrain it")
    return blob
