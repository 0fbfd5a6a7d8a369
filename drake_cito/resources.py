"""Where the model files are: ``package://drake_cito/urdf/...``.

The files ship inside the installed package as ``drake_cito.models`` (the
repository's ``models/`` folder); nothing depends on the working directory.
"""

from __future__ import annotations

import importlib.resources
from pathlib import Path

PACKAGE_NAME = "drake_cito"
SAWYER_URL = "package://drake_cito/urdf/sawyer.urdf"
CUBE_URL = "package://drake_cito/urdf/cube.urdf"
TABLE_URL = "package://drake_cito/urdf/table.urdf"


def models_dir() -> Path:
    """The folder holding package.xml and urdf/."""
    return Path(str(importlib.resources.files("drake_cito.models")))


def resolve(url: str) -> Path:
    """The file behind a package://drake_cito/... URL."""
    prefix = f"package://{PACKAGE_NAME}/"
    if not url.startswith(prefix):
        raise ValueError(f"url must start with {prefix}, got {url!r}")
    path = models_dir() / url[len(prefix):]
    if not path.is_file():
        raise FileNotFoundError(path)
    return path


def link_names(url: str) -> list[str]:
    """The <link> names of a URDF file."""
    import xml.etree.ElementTree as ET

    return [e.get("name") for e in ET.parse(resolve(url)).getroot().iter("link")]


def collision_box_size(url: str, name: str) -> tuple[float, float, float]:
    """The size (x, y, z) [m] of the <collision name=...> box of a URDF file."""
    import xml.etree.ElementTree as ET

    for c in ET.parse(resolve(url)).getroot().iter("collision"):
        box = c.find("geometry/box")
        if c.get("name") == name and box is not None:
            x, y, z = (float(v) for v in box.get("size").split())
            return x, y, z
    raise ValueError(f"{url} has no collision box named {name!r}")


def joint_efforts(url: str, joints) -> list[float]:
    """The <limit effort=...> of each named <joint> of a URDF file, in the order given
    [N m for a revolute joint]."""
    import xml.etree.ElementTree as ET

    root = ET.parse(resolve(url)).getroot()
    limits = {e.get("name"): e.find("limit") for e in root.iter("joint")}
    missing = [j for j in joints if limits.get(j) is None or limits[j].get("effort") is None]
    if missing:
        raise ValueError(f"{url} gives no effort limit for {', '.join(missing)}")
    return [float(limits[j].get("effort")) for j in joints]
