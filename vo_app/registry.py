"""Front-end registry: names → classes, imported lazily.

``vo-run`` and ``vo-eval`` never list front ends by hand; they ask this registry. Entries are
import strings so that listing does not import torch, pycolmap, ... until a front end is used, and
so that this module (low in the floors) does not import the packages that build on it.
A front end class is constructed with keyword options (``cls(**options)``); each class documents
which options it takes and ignores none silently.
"""

from __future__ import annotations

import importlib

from vo_core.errors import InputError
from vo_core.frontend import FrontEnd

FRONTENDS: dict[str, str] = {
    "orb": "baselines.opencv_vo:OrbFrontEnd",
    "orb-map": "baselines.orb_map:OrbMapFrontEnd",
    "klt": "baselines.opencv_vo:KltFrontEnd",
    "colmap": "baselines.colmap_vo:ColmapFrontEnd",
    "learned": "vo_app.frontends.learned:LearnedFrontEnd",
    "hybrid": "vo_app.frontends.hybrid:HybridFrontEnd",
}


def frontend_class(name: str) -> type[FrontEnd]:
    if name not in FRONTENDS:
        raise InputError(f"unknown front end {name!r}", f"choose one of: {', '.join(FRONTENDS)}")
    module, attr = FRONTENDS[name].split(":")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise InputError(f"front end {name!r} is not available in this build ({err})",
                         "choose another --frontend") from None


def is_available(name: str) -> bool:
    try:
        frontend_class(name)
        return True
    except InputError:
        return False


def build_frontend(name: str, **options) -> FrontEnd:
    return frontend_class(name)(**options)
