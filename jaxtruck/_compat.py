"""The import paths of jaxtruck 0.9, kept for one minor version (removed in 0.11).

Before 0.10 the package was one flat folder (`jaxtruck.ensemble`, `jaxtruck.warning`, ...).
Importing one of those names still works: it gives a module that looks each name up where it
lives now, with a `DeprecationWarning` that says where to import it from. The same holds for
the few names that left a module (`jaxtruck.paper.ROLL_LIMIT_DEG`, ...).
"""

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings


MOVED = {  # old module: (where to import from now, modules that hold its names)
    "params": ("jaxtruck.model", ("jaxtruck.model", "jaxtruck.model._params",
                                  "jaxtruck.model._fields", "jaxtruck.model._validation")),
    "state": ("jaxtruck.model", ("jaxtruck.model._state",)),
    "kinematics": ("jaxtruck.model (the kinematics functions are internal now, in "
                   "jaxtruck.model._kinematics)", ("jaxtruck.model._kinematics",)),
    "tyres": ("jaxtruck.model", ("jaxtruck.model._tyres",)),
    "forces": ("jaxtruck.model (the force elements are internal now, in "
               "jaxtruck.model._forces)", ("jaxtruck.model._forces",)),
    "residual": ("jaxtruck.model", ("jaxtruck.model._residual",)),
    "paths": ("jaxtruck.sim", ("jaxtruck.sim._paths",)),
    "controllers": ("jaxtruck.sim", ("jaxtruck.sim._controllers", "jaxtruck.sim._signals")),
    "scenarios": ("jaxtruck.sim", ("jaxtruck.sim._catalogue", "jaxtruck.sim._scenario")),
    "simulate": ("jaxtruck.sim", ("jaxtruck.sim._simulate",)),
    "solvers": ("jaxtruck.sim", ("jaxtruck.sim._solvers",)),
    "distributions": ("jaxtruck.uncertainty", ("jaxtruck.uncertainty._distributions",)),
    "ensemble": ("jaxtruck.uncertainty", ("jaxtruck.uncertainty._rollout",
                                          "jaxtruck.uncertainty._protocol")),
    "propagation": ("jaxtruck.uncertainty", ("jaxtruck.uncertainty._propagation",)),
    "sensitivity": ("jaxtruck.uncertainty", ("jaxtruck.uncertainty._sensitivity",
                                             "jaxtruck.uncertainty._sweep",
                                             "jaxtruck.uncertainty")),
    "warning": ("jaxtruck.safety", ("jaxtruck.safety._indicators",)),
    "adaptation": ("jaxtruck.safety", ("jaxtruck.safety._adaptation",
                                       "jaxtruck.safety._evaluation")),
    "report": ("jaxtruck.paper", ("jaxtruck.paper._report", "jaxtruck.paper._claims")),
    "host": ("jaxtruck", ("jaxtruck._host",)),
}

RENAMED = {  # (module, old name): (new module, new name)
    ("jaxtruck.params", "PAPER_VALUES"): ("jaxtruck.model", "PAPER_PARAMETERS"),
    ("jaxtruck.paper", "ROLL_LIMIT_DEG"): ("jaxtruck.model", "ROLL_LIMIT_DEG"),
    ("jaxtruck.paper", "OSCILLATION_RATE"): ("jaxtruck.safety", "OSCILLATION_RATE"),
    ("jaxtruck.paper", "_oscillating"): ("jaxtruck.paper", "oscillation_count"),
    ("jaxtruck.plotting", "eps_prefix"): ("jaxtruck.io", "eps_prefix"),
}


def _stacklevel() -> int:
    """The stack level of the first frame outside the import machinery and this module (the
    import machinery's frames are not counted: `warnings` skips them)."""
    frame, level = sys._getframe(1), 1
    while frame is not None:
        name = frame.f_code.co_filename
        if not name.startswith("<frozen"):
            if name != __file__:
                return level
            level += 1
        frame = frame.f_back
    return level


def deprecated(old: str, new: str) -> None:
    warnings.warn(f"{old} is deprecated since jaxtruck 0.10 and removed in 0.11: use {new}",
                  DeprecationWarning, stacklevel=_stacklevel())


def renamed(module: str, name: str):
    """The value of a name that left `module` (with a warning), or AttributeError."""
    if (module, name) not in RENAMED:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    new_module, new_name = RENAMED[module, name]
    value = getattr(importlib.import_module(new_module), new_name)
    deprecated(f"{module}.{name}", f"{new_module}.{new_name}")
    return frozenset(value) if name == "PAPER_VALUES" else value


class _Moved(types.ModuleType):
    """An old module: each attribute is looked up in the modules that hold its names now."""

    def __init__(self, name: str, home: str, holders: tuple[str, ...]):
        super().__init__(name, f"Moved: import from {home} (deprecated path).")
        self._home, self._holders = home, holders

    def __getattr__(self, attr):
        if attr.startswith("__"):
            raise AttributeError(attr)
        for holder in self._holders:
            mod = importlib.import_module(holder)
            if attr in vars(mod):
                return vars(mod)[attr]
        try:
            return renamed(self.__name__, attr)
        except AttributeError:
            raise AttributeError(f"module {self.__name__!r} has no attribute {attr!r} (it moved "
                                 f"to {self._home})") from None

    def __dir__(self):
        return sorted({n for h in self._holders for n in vars(importlib.import_module(h))})


class _Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Finds the old module paths `jaxtruck.<old>` and loads them as `_Moved` modules."""

    def find_spec(self, fullname, path=None, target=None):
        head, _, tail = fullname.partition(".")
        if head == "jaxtruck" and tail in MOVED:
            return importlib.machinery.ModuleSpec(fullname, self)
        return None

    def create_module(self, spec):
        home, holders = MOVED[spec.name.partition(".")[2]]
        deprecated(spec.name, home)
        return _Moved(spec.name, home, holders)

    def exec_module(self, module):
        pass


def install() -> None:
    """Make the old module paths importable (once per process)."""
    if not any(isinstance(f, _Finder) for f in sys.meta_path):
        sys.meta_path.append(_Finder())


def module_attribute(name: str):
    """`jaxtruck.<old module>` as an attribute of the package (the old re-exports)."""
    if name in MOVED:
        return importlib.import_module(f"jaxtruck.{name}")
    raise AttributeError(f"module 'jaxtruck' has no attribute {name!r}")


class Package(types.ModuleType):
    """The class of the `jaxtruck` package module: importing an old module path (say
    `jaxtruck.simulate`) binds it as an attribute of the package, which must not replace the
    package's own name (the function `jaxtruck.simulate`)."""

    def __setattr__(self, name, value):
        if isinstance(value, _Moved) and name in vars(self):
            return
        super().__setattr__(name, value)
