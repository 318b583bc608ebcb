"""The controller table: loadersim's own controllers and those of outside packages.

Outside packages register a `Controller` subclass in the entry-point group
`loadersim.controllers` (name = the controller's name), without editing loadersim.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import entry_points

from loadersim.controllers.base import Command, ControlContext, Controller, Reference
from loadersim.exceptions import ControllerNotFound

ENTRY_POINT_GROUP = "loadersim.controllers"

_BUILTIN = {
    "nmpc": "loadersim.controllers.nmpc:NMPC",
    "pid": "loadersim.controllers.pid:PID",
    "smc": "loadersim.controllers.smc:SMC",
}
_REGISTERED: dict[str, type[Controller]] = {}


def register(name: str, cls: type[Controller]) -> None:
    """Adds a controller class to the table under `name` (at run time, e.g. in a test)."""
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise TypeError(f"{cls!r} is not a Controller subclass")
    _REGISTERED[name] = cls


def _load(target: str) -> type[Controller]:
    module, _, attr = target.partition(":")
    return getattr(import_module(module), attr)


def _entry_points() -> dict:
    return {ep.name: ep for ep in entry_points(group=ENTRY_POINT_GROUP)}


def available() -> list[str]:
    """Names of every controller that can be built, sorted."""
    return sorted({*_BUILTIN, *_REGISTERED, *_entry_points()})


def controller_class(name: str) -> type[Controller]:
    """The controller class registered as `name`.

    Raises:
        ControllerNotFound: no such name; the message lists the valid ones.
    """
    if name in _REGISTERED:
        return _REGISTERED[name]
    if name in _BUILTIN:
        return _load(_BUILTIN[name])
    eps = _entry_points()
    if name in eps:
        cls = eps[name].load()
        register(name, cls)
        return cls
    raise ControllerNotFound(f"no controller named {name!r}; available: {', '.join(available())}")


__all__ = ["Command", "ControlContext", "Controller", "Reference", "available",
           "controller_class", "register", "ENTRY_POINT_GROUP"]
