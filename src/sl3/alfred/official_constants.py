"""ALFRED's `gen/constants.py` as sl3's `constants.json`, read by parsing the file, never by running it.

ALFRED ships its class lists as Python (lists, sets, `range`s, a few in-place edits such as
`VAL_RECEPTACLE_OBJECTS['DiningTable'] = ...` and `del ...`). A downloaded file is untrusted input, so it is
read with `ast` and evaluated by a small interpreter that knows only literals, names bound earlier in the file,
containers, comprehensions and a fixed list of pure builtins and methods. A statement outside that subset
(an import, a function, a call to anything else) is skipped and the names it binds are unknown; a required
name left unknown is an error that names the file and the name.
"""

from __future__ import annotations

import ast
import json
import operator
from collections import OrderedDict
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from sl3.errors import DataError

# the names sl3 reads from constants.json (sl3.alfred.constants, sl3.sim.state)
REQUIRED = (
    "AGENT_HORIZON_ADJ", "AGENT_ROTATE_ADJ", "AGENT_STEP_SIZE", "CAMERA_HEIGHT_OFFSET", "GOALS", "GOALS_VALID",
    "HORIZON_GRANULARITY", "MOVABLE_RECEPTACLES", "OBJECTS", "OBJECTS_PLURAL", "OBJECTS_SINGULAR",
    "OPENABLE_CLASS_LIST", "RECEPTACLES", "SCENE_TYPE", "VAL_ACTION_OBJECTS", "VAL_RECEPTACLE_OBJECTS",
    "VISIBILITY_DISTANCE",
)

_FUNCTIONS: dict[str, Callable[..., Any]] = {
    "list": list, "set": set, "frozenset": frozenset, "tuple": tuple, "dict": dict, "range": range,
    "sorted": sorted, "len": len, "min": min, "max": max, "int": int, "float": float, "str": str,
    "OrderedDict": OrderedDict,
}
# methods that only read or edit the container they are called on
_METHODS = {"keys", "values", "items", "copy", "lower", "upper", "extend", "append", "update", "add", "union",
            "difference", "intersection"}
_BINOPS: dict[type[ast.operator], Callable[[Any, Any], Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv,
    ast.FloorDiv: operator.floordiv, ast.BitOr: operator.or_, ast.BitAnd: operator.and_,
}


class _Unsupported(Exception):
    """An expression outside the subset this reader evaluates."""


class _Reader:
    def __init__(self) -> None:
        self.env: dict[str, Any] = {}

    def value(self, node: ast.expr, local: dict[str, Any] | None = None) -> Any:
        local = local or {}
        if isinstance(node, ast.Constant):
            return node.value
        if isinstance(node, ast.Name):
            if node.id in local:
                return local[node.id]
            if node.id in self.env:
                return self.env[node.id]
            if node.id in _FUNCTIONS:
                return _FUNCTIONS[node.id]
            raise _Unsupported(f"unknown name {node.id}")
        if isinstance(node, (ast.List, ast.Tuple, ast.Set)):
            items = [self.value(e, local) for e in node.elts]
            return {ast.List: list, ast.Tuple: tuple, ast.Set: set}[type(node)](items)
        if isinstance(node, ast.Dict):
            if any(k is None for k in node.keys):
                raise _Unsupported("** in a dict")
            return {self.value(k, local): self.value(v, local) for k, v in zip(node.keys, node.values)}  # type: ignore[arg-type]
        if isinstance(node, ast.BinOp) and type(node.op) in _BINOPS:
            return _BINOPS[type(node.op)](self.value(node.left, local), self.value(node.right, local))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -self.value(node.operand, local)
        if isinstance(node, ast.Subscript):
            return self.value(node.value, local)[self.value(node.slice, local)]
        if isinstance(node, ast.Call):
            return self.call(node, local)
        if isinstance(node, (ast.ListComp, ast.SetComp, ast.DictComp)):
            return self.comprehension(node, local)
        raise _Unsupported(type(node).__name__)

    def call(self, node: ast.Call, local: dict[str, Any]) -> Any:
        if node.keywords:
            raise _Unsupported("keyword arguments")
        args = [self.value(a, local) for a in node.args]
        f = node.func
        if isinstance(f, ast.Name) and f.id in _FUNCTIONS and f.id not in self.env and f.id not in local:
            return _FUNCTIONS[f.id](*args)
        if isinstance(f, ast.Attribute) and f.attr in _METHODS:
            obj = self.value(f.value, local)
            if not isinstance(obj, (list, set, dict, str, OrderedDict)):
                raise _Unsupported(f"method {f.attr} of {type(obj).__name__}")
            return getattr(obj, f.attr)(*args)
        raise _Unsupported("a call outside the pure builtins")

    def comprehension(self, node: ast.ListComp | ast.SetComp | ast.DictComp, local: dict[str, Any]) -> Any:
        if len(node.generators) != 1:
            raise _Unsupported("nested comprehension")
        gen = node.generators[0]
        if not isinstance(gen.target, ast.Name) or gen.is_async:
            raise _Unsupported("comprehension target")
        out: list[Any] = []
        for item in self.value(gen.iter, local):
            scope = {**local, gen.target.id: item}
            if all(self.value(c, scope) for c in gen.ifs):
                if isinstance(node, ast.DictComp):
                    out.append((self.value(node.key, scope), self.value(node.value, scope)))
                else:
                    out.append(self.value(node.elt, scope))
        return dict(out) if isinstance(node, ast.DictComp) else (set(out) if isinstance(node, ast.SetComp) else out)

    def assign(self, target: ast.expr, value: Any) -> None:
        if isinstance(target, ast.Name):
            self.env[target.id] = value
        elif isinstance(target, ast.Subscript) and isinstance(target.value, ast.Name) and target.value.id in self.env:
            self.env[target.value.id][self.value(target.slice)] = value
        else:
            raise _Unsupported("assignment target")

    def statement(self, node: ast.stmt) -> None:
        try:
            if isinstance(node, ast.Assign):
                v = self.value(node.value)
                for t in node.targets:
                    self.assign(t, v)
            elif isinstance(node, ast.AnnAssign) and node.value is not None:
                self.assign(node.target, self.value(node.value))
            elif isinstance(node, ast.Expr) and isinstance(node.value, ast.Call):
                self.call(node.value, {})
            elif isinstance(node, ast.Delete):
                for t in node.targets:
                    if not (isinstance(t, ast.Subscript) and isinstance(t.value, ast.Name)):
                        raise _Unsupported("del target")
                    del self.env[t.value.id][self.value(t.slice)]
            else:
                raise _Unsupported(type(node).__name__)
        except (_Unsupported, KeyError, TypeError, IndexError, ValueError, AttributeError):
            for name in _bound_names(node):
                self.env.pop(name, None)


def _bound_names(node: ast.stmt) -> Iterable[str]:
    for n in ast.walk(node):
        if isinstance(n, ast.Name) and isinstance(n.ctx, (ast.Store, ast.Del)):
            yield n.id
        elif isinstance(n, ast.Subscript) and isinstance(n.value, ast.Name) and isinstance(n.ctx, (ast.Store, ast.Del)):
            yield n.value.id
        elif isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and isinstance(n.func.value, ast.Name):
            yield n.func.value.id  # an in-place method call that failed leaves its object unknown


def _jsonable(v: Any) -> Any:
    # sets are sorted (their order in the file means nothing); lists, tuples and ranges keep their order
    if isinstance(v, (set, frozenset)):
        return sorted(_jsonable(x) for x in v)
    if isinstance(v, (list, tuple, range)):
        return [_jsonable(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _jsonable(x) for k, x in v.items()}
    return v


def constants_from_source(text: str, where: str = "constants.py") -> dict[str, Any]:
    """The REQUIRED names of an ALFRED `gen/constants.py`, as JSON values. Raises DataError naming `where` and
    the missing names when the file cannot be parsed or a required name cannot be read without running code."""
    try:
        tree = ast.parse(text, filename=where)
    except SyntaxError as exc:
        raise DataError(f"{where}: not Python ALFRED's constants.py would be ({exc.msg} at line {exc.lineno})") from exc
    reader = _Reader()
    for node in tree.body:
        reader.statement(node)
    missing = [k for k in REQUIRED if k not in reader.env]
    if missing:
        raise DataError(f"{where}: cannot read {', '.join(missing)} from the file without running it "
                        "(expected ALFRED's gen/constants.py)")
    return {k: _jsonable(reader.env[k]) for k in REQUIRED}


def constants_json_text(constants: dict[str, Any]) -> str:
    """The bytes sl3 writes as constants.json (sorted keys, one-space indent, as the compact data has)."""
    return json.dumps(constants, indent=1, sort_keys=True)


def write_constants_json(source: Path, out: Path) -> None:
    from sl3.io import atomic_write_text

    text = source.read_text(encoding="utf-8")
    atomic_write_text(out, constants_json_text(constants_from_source(text, str(source))))
