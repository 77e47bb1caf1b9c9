"""Where hsn_sim finds its model file and pretrained artifacts, the user's motion data and its cache.

The data folder holds raw motion capture as users downloaded it; the cache holds what
``hsn-sim data import`` made of it. Both default to per-user folders and are overridden by
environment variables, so the package never needs to know where a checkout lives.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

import platformdirs

DATA_ENV = "HSN_SIM_DATA"
CACHE_ENV = "HSN_SIM_CACHE"


def asset_path(name: str) -> Path:
    """Path of a model asset such as ``humanoid.xml``.

    An installed wheel carries the assets inside the package (``hsn_sim/assets``); a source
    checkout keeps them in the top-level ``assets/`` folder.
    """
    packaged = Path(str(resources.files("hsn_sim"))) / "assets" / name
    if packaged.is_file():
        return packaged
    checkout = Path(__file__).resolve().parent.parent / "assets" / name
    if checkout.is_file():
        return checkout
    raise FileNotFoundError(f"asset {name!r} not found in {packaged.parent} nor in {checkout.parent}")


def data_dir() -> Path:
    """Folder of raw motion-capture data: ``$HSN_SIM_DATA`` or the per-user data folder."""
    env = os.environ.get(DATA_ENV)
    return Path(env).expanduser() if env else Path(platformdirs.user_data_dir("hsn_sim")) / "mocap"


def cache_dir() -> Path:
    """Folder of imported datasets: ``$HSN_SIM_CACHE`` or the per-user cache folder."""
    env = os.environ.get(CACHE_ENV)
    return Path(env).expanduser() if env else Path(platformdirs.user_cache_dir("hsn_sim"))


def policies_dir() -> Path:
    """Folder of the pretrained artifacts (``policies/``): inside an installed wheel, or the checkout's."""
    packaged = Path(str(resources.files("hsn_sim"))) / "policies"
    if packaged.is_dir():
        return packaged
    return Path(__file__).resolve().parent.parent / "policies"


def packaged_or_path(spec: str | Path) -> Path:
    """A folder or file as given, or else a pretrained artifact by name ('tracker', 'policies/tracker'),
    so that the README's commands work from any directory."""
    path = Path(spec).expanduser()
    if path.exists():
        return path
    parts = path.parts[1:] if path.parts[:1] == ("policies",) else path.parts
    packaged = policies_dir().joinpath(*parts) if parts and not path.is_absolute() else None
    if packaged is not None and packaged.exists():
        return packaged
    known = sorted(p.name for p in policies_dir().iterdir() if p.is_dir())
    raise FileNotFoundError(f"{spec}: no such file or folder, nor a pretrained artifact (packaged: {', '.join(known)})")
