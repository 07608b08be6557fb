"""Every public function, class and method of the package says what it does."""

from __future__ import annotations

import importlib
import inspect
import pkgutil

import pipeline


def _public_objects():
    for info in pkgutil.walk_packages(pipeline.__path__, "pipeline."):
        if info.name.endswith("__main__"):
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            if name.startswith("_") or getattr(obj, "__module__", None) != module.__name__:
                continue
            if inspect.isfunction(obj):
                yield f"{module.__name__}.{name}", obj
            elif inspect.isclass(obj):
                yield f"{module.__name__}.{name}", obj
                for attr, member in vars(obj).items():
                    if attr.startswith("_"):
                        continue
                    if isinstance(member, property):
                        member = member.fget
                    if inspect.isfunction(member) or isinstance(member, classmethod):
                        yield f"{module.__name__}.{name}.{attr}", member


def test_every_public_function_and_class_has_a_docstring():
    missing = sorted(name for name, obj in _public_objects() if not inspect.getdoc(obj))
    assert not missing, f"{len(missing)} without a docstring: {', '.join(missing)}"
