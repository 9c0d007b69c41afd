"""Import every sl3 module under the interpreter that runs this script, with third-party packages replaced by
permissive stand-ins: what runs at import time (stdlib imports such as `typing.Self`, syntax, class bodies,
module-level stdlib calls) is that interpreter's own. Run by tests/test_python_floor.py under the oldest Python
that pyproject.toml declares; third-party packages need not be installed there.

    python3.10 tests/python_floor_import.py src
"""
import importlib
import importlib.abc
import importlib.machinery
import pkgutil
import sys
import types

SRC = sys.argv[1]
sys.path.insert(0, SRC)


class _Base:
    """What a class that subclasses a stand-in (e.g. `torch.nn.Module`) gets as its base."""

    def __init__(self, *a, **k):
        pass


class Dummy:
    """Any attribute of a stubbed package: callable, subscriptable, usable as a base class and in arithmetic."""

    def __init__(self, *a, **k):
        pass

    def __getattr__(self, name):
        if name.startswith("__") and name.endswith("__"):
            raise AttributeError(name)
        return Dummy()

    def __call__(self, *a, **k):
        if len(a) == 1 and callable(a[0]) and not k:
            return a[0]  # a decorator: keep the function
        return Dummy()

    def __mro_entries__(self, bases):
        return (_Base,)

    def __getitem__(self, k):
        return Dummy()

    def __iter__(self):
        return iter(())

    def __or__(self, o):
        return Dummy()

    __ror__ = __or__

    def __bool__(self):
        return True

    def _op(self, *a):
        return Dummy()

    for _name in ("neg", "pos", "add", "radd", "sub", "rsub", "mul", "rmul", "truediv", "rtruediv", "floordiv",
                  "pow", "rpow", "mod", "and", "rand", "lt", "le", "gt", "ge", "matmul", "invert", "abs"):
        locals()[f"__{_name}__"] = _op
    del _name

    def __int__(self):
        return 1

    def __float__(self):
        return 1.0

    def __index__(self):
        return 1


class StubModule(types.ModuleType):
    def __getattr__(self, name):
        if name.startswith("__") and name.endswith("__"):
            raise AttributeError(name)
        return Dummy()


class Finder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path, target=None):
        top = fullname.split(".")[0]
        if top in sys.stdlib_module_names or top == "sl3":
            return None
        return importlib.machinery.ModuleSpec(fullname, self, is_package=True)

    def create_module(self, spec):
        m = StubModule(spec.name)
        m.__path__ = []
        return m

    def exec_module(self, module):
        pass


sys.meta_path.insert(0, Finder())
import sl3  # noqa: E402

failed = []
names = ["sl3"] + [m.name for m in pkgutil.walk_packages(sl3.__path__, "sl3.") if not m.name.endswith("__main__")]
for name in names:
    try:
        importlib.import_module(name)
    except Exception as exc:  # noqa: BLE001 (report every module that does not import, not just the first)
        failed.append(f"{name}: {type(exc).__name__}: {exc}")
print(f"imported {len(names) - len(failed)} of {len(names)} modules under Python {sys.version.split()[0]}")
for f in failed:
    print("FAILED", f)
sys.exit(1 if failed else 0)
