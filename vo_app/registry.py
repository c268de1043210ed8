"""Front-end registry: names → classes, the built-in ones and the ones other packages plug in.

``vo-run --frontend``, ``vo-eval --methods`` and the suites ask this registry and never list front
ends themselves. Entries are import strings, so listing them imports neither torch nor pycolmap.

A package adds its own front end by declaring an entry point in the ``monovo.frontends`` group::

    # the plug-in's pyproject.toml
    [project.entry-points."monovo.frontends"]
    my-vo = "my_package.frontend:MyFrontEnd"

after which ``vo-run --frontend my-vo`` and ``vo-eval --methods klt,my-vo`` run it through the same
pipeline. A front end is a :class:`vo_core.frontend.FrontEnd` subclass constructed with keyword
options; what it accepts from the command line it declares itself in ``cli_options`` (e.g.
``{"device", "weights"}``), and what it offers a back end in ``online`` and ``persistent_track_ids``.
"""

from __future__ import annotations

import importlib
from importlib.metadata import entry_points

from vo_core.errors import InputError
from vo_core.frontend import FrontEnd

__all__ = ["BUILTIN_FRONTENDS", "ENTRY_POINT_GROUP", "frontend_names", "frontend_targets", "frontend_class",
           "is_available", "available_frontends", "frontends_taking", "build_frontend"]

BUILTIN_FRONTENDS: dict[str, str] = {
    "orb": "baselines.opencv_vo:OrbFrontEnd",
    "orb-map": "baselines.orb_map:OrbMapFrontEnd",
    "klt": "baselines.opencv_vo:KltFrontEnd",
    "colmap": "baselines.colmap_vo:ColmapFrontEnd",
    "learned": "vo_app.frontends.learned:LearnedFrontEnd",
    "hybrid": "vo_app.frontends.hybrid:HybridFrontEnd",
}

ENTRY_POINT_GROUP = "monovo.frontends"


def frontend_targets() -> dict[str, str]:
    """Name → ``"module:Class"`` of every front end: the built-in ones, then the plug-ins' (a plug-in
    cannot take a built-in name: ``klt`` always means monovo's klt)."""
    targets = dict(BUILTIN_FRONTENDS)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        targets.setdefault(ep.name, ep.value)
    return targets


def frontend_names() -> list[str]:
    return list(frontend_targets())


def frontend_class(name: str) -> type[FrontEnd]:
    targets = frontend_targets()
    if name not in targets:
        raise InputError(f"unknown front end {name!r}", f"choose one of: {', '.join(targets)}")
    module, _, attr = targets[name].partition(":")
    try:
        cls = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as err:
        raise InputError(f"front end {name!r} is not available in this build ({err})",
                         "choose another front end") from None
    if not (isinstance(cls, type) and issubclass(cls, FrontEnd)):
        raise InputError(f"front end {name!r} ({targets[name]}) is not a vo_core.frontend.FrontEnd subclass",
                         f"fix the {ENTRY_POINT_GROUP} entry point of the package that declares it")
    return cls


def is_available(name: str) -> bool:
    try:
        frontend_class(name)
        return True
    except InputError:
        return False


def available_frontends() -> dict[str, type[FrontEnd]]:
    """Name → class of every front end that imports in this build (the others are left out)."""
    classes = {}
    for name in frontend_names():
        try:
            classes[name] = frontend_class(name)
        except InputError:
            continue
    return classes


def frontends_taking(option: str) -> list[str]:
    """The front ends (available in this build) that declare ``option`` in their ``cli_options``."""
    return [name for name, cls in available_frontends().items() if option in cls.cli_options]


def build_frontend(name: str, **options) -> FrontEnd:
    return frontend_class(name)(**options)
