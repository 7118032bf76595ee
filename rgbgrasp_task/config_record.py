"""What a built part (a policy, its reconstructor, detector, depth prior) is made of, as plain
JSON, and a digest of it: a run directory stores the record of each policy it was run with, so
that a resume after a changed default (a preset's step count, a detector's margin, retrained
weights) is refused instead of mixing old and new records under one name.

The record is read off the built object, not off the options that built it, so defaults that
the options leave unsaid are in it: a part's own `config_record()` when it has one, else its
class and its public attributes, recursively (dataclasses field by field, functions by
"module:qualname", torch modules, arrays and lists of more than `MAX_LISTED_NUMBERS` numbers
by a SHA-256 of their values, so a 40^3 grid is a line, not 64,000 numbers). Left out: private
attributes (`_name`), those a class names in `record_excludes` (what it measured, where it
keeps things), and whatever holds no value of its own (an object with no attributes, such as a
`torch.device`: where a part computes, not what). A part whose attributes change from one
build to the next (a timestamp) defines `config_record()` to say what it is made of.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import importlib
import json
import sys
from collections.abc import Mapping
from pathlib import PurePath
from typing import Any

MAX_DEPTH = 8
"""Nesting beyond which a record names an object's class only (a guard against cycles)."""
MAX_LISTED_NUMBERS = 64
"""A list or tuple of numbers (nested: a grid) with more entries than this is recorded by its
shape and a SHA-256 of its values, as an array is; shorter ones are listed."""


def config_record(part: Any) -> Any:
    """The JSON-able record of `part` (see the module docstring); the same for equal parts in
    any process."""
    return _record(part, 0, set())


def record_sha256(record: Any) -> str:
    """Hex SHA-256 of `record` as canonical JSON (sorted keys, no spaces)."""
    text = json.dumps(record, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def record_differences(
    old: Any, new: Any, path: str = "", added: list[str] | None = None
) -> list[str]:
    """The dotted paths at which two records differ, each with both values:
    `["reconstructor.nerf_config.trainer.steps: 300 -> 200"]`. With an `added` list, the
    fields only `new` has (a setting added to the code since `old` was recorded) go there
    instead, as `"path: value"`, unless the class names the setting in its
    `settings_before_they_existed` with another value than `new`'s: a default that changed
    what the code does is a difference. A field only `old` has (a setting removed from the
    code since) is no difference where the class `new` names lists it in its `settings_removed`
    at `old`'s value (what the code now always does), and a difference otherwise."""
    if isinstance(old, Mapping) and isinstance(new, Mapping):
        differences = []
        before_existed = settings_before_they_existed(new)
        removed = settings_removed(new)
        for key in sorted(set(old) | set(new), key=str):
            where = f"{path}.{key}" if path else str(key)
            if key not in old:
                if key in before_existed and _record(before_existed[key], 0, set()) != new[key]:
                    differences.append(
                        f"{where}: (absent: {_short(before_existed[key])} before the setting "
                        f"existed) -> {_short(new[key])}"
                    )
                elif added is None:
                    differences.append(f"{where}: (absent) -> {_short(new[key])}")
                else:
                    added.append(f"{where}: {_short(new[key])}")
            elif key not in new:
                if key not in removed:
                    differences.append(f"{where}: {_short(old[key])} -> (absent)")
                elif old[key] != _record(removed[key], 0, set()):
                    differences.append(
                        f"{where}: {_short(old[key])} -> (removed: the code now always does "
                        f"{_short(_record(removed[key], 0, set()))})"
                    )
            else:
                differences.extend(record_differences(old[key], new[key], where, added))
        return differences
    if old == new:
        return []
    return [f"{path or '(record)'}: {_short(old)} -> {_short(new)}"]


def settings_before_they_existed(record: Mapping) -> Mapping[str, Any]:
    """The `settings_before_they_existed` of the class a record names (its module imported if
    it is not yet): for settings added to a class whose default does something else than the
    code did before, what it did before (``{"mlp_backend": "torch"}``); {} for any other record
    or a class that does not import."""
    return _class_mapping(record, "settings_before_they_existed")


def settings_removed(record: Mapping) -> Mapping[str, Any]:
    """The `settings_removed` of the class a record names (its module imported if it is not
    yet): for settings removed from a class, the value the code now always behaves as
    (``{"finger_margin": 0.0}``), so that a record made while the setting existed and held
    that value is no different; {} for any other record or a class that does not import."""
    return _class_mapping(record, "settings_removed")


def _class_mapping(record: Mapping, attribute: str) -> Mapping[str, Any]:
    """The mapping `attribute` of the class that `record["class"]` names, or {}."""
    path = record.get("class")
    if not isinstance(path, str):
        return {}
    module, _, name = path.rpartition(".")
    if module not in sys.modules:
        try:
            importlib.import_module(module)
        except Exception:  # noqa: BLE001 - a record of a class gone or elsewhere: nothing known
            return {}
    cls = getattr(sys.modules.get(module), name, None)
    found = getattr(cls, attribute, None)
    return found if isinstance(found, Mapping) else {}


def class_path(value: Any) -> str:
    """ "module.QualName" of `value`'s class."""
    cls = type(value)
    return f"{cls.__module__}.{cls.__qualname__}"


def _short(value: Any, limit: int = 80) -> str:
    text = json.dumps(value, sort_keys=True)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _record(value: Any, depth: int, seen: set[int]) -> Any:
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, enum.Enum):
        return _record(value.value, depth, seen)
    if isinstance(value, PurePath):
        return str(value)
    if callable(getattr(value, "config_record", None)) and not isinstance(value, type):
        return value.config_record()
    array = _array_digest(value)
    if array is not None:
        return array
    if isinstance(value, Mapping):
        return {str(k): _record(v, depth + 1, seen) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        digest = _number_list_digest(value)
        if digest is not None:
            return digest
        return [_record(v, depth + 1, seen) for v in value]
    if isinstance(value, (set, frozenset)):
        return sorted((_record(v, depth + 1, seen) for v in value), key=json.dumps)
    if isinstance(value, type) or _is_function(value):
        return f"{value.__module__}:{value.__qualname__}"
    if depth >= MAX_DEPTH or id(value) in seen:
        return {"class": class_path(value)}
    seen = seen | {id(value)}
    if dataclasses.is_dataclass(value):
        fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value)}
    else:
        excluded = set(getattr(value, "record_excludes", ()))
        fields = {
            k: v
            for k, v in getattr(value, "__dict__", {}).items()
            if not k.startswith("_") and k not in excluded
        }
    record = {"class": class_path(value)}
    record.update({k: _record(v, depth + 1, seen) for k, v in fields.items()})
    return record


def _is_function(value: Any) -> bool:
    return callable(value) and hasattr(value, "__qualname__") and hasattr(value, "__module__")


def _array_digest(value: Any) -> dict | None:
    """{"class", "sha256"} of a torch module's state or a tensor's or an array's values, else
    None. torch is looked at only when it is already imported (a part made of torch imported
    it)."""
    import numpy as np

    torch = sys.modules.get("torch")
    if torch is not None and isinstance(value, torch.nn.Module):
        digest = hashlib.sha256()
        for name, tensor in value.state_dict().items():
            digest.update(name.encode())
            digest.update(_tensor_bytes(tensor))
        return {"class": class_path(value), "sha256": digest.hexdigest()}
    if torch is not None and isinstance(value, torch.Tensor):
        return {"class": "torch.Tensor", "sha256": hashlib.sha256(_tensor_bytes(value)).hexdigest()}
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        digest = hashlib.sha256(f"{a.dtype}{a.shape}".encode() + a.tobytes()).hexdigest()
        return {"class": "numpy.ndarray", "sha256": digest}
    return None


def _number_list_digest(value: list | tuple) -> dict | None:
    """{"class", "shape", "sha256"} of a (nested) list or tuple of more than
    `MAX_LISTED_NUMBERS` numbers, else None."""
    import numpy as np

    if len(value) == 0 or not isinstance(value[0], (int, float, list, tuple)):
        return None
    try:
        a = np.asarray(value)
    except (ValueError, TypeError):  # ragged, or not numbers
        return None
    if a.dtype.kind not in "biuf" or a.size <= MAX_LISTED_NUMBERS:
        return None
    a = np.ascontiguousarray(a)
    digest = hashlib.sha256(f"{a.dtype}{a.shape}".encode() + a.tobytes()).hexdigest()
    return {"class": type(value).__name__, "shape": list(a.shape), "sha256": digest}


def _tensor_bytes(tensor: Any) -> bytes:
    torch = sys.modules["torch"]
    t = tensor.detach().to("cpu").contiguous()
    return f"{t.dtype}{tuple(t.shape)}".encode() + t.view(-1).view(torch.uint8).numpy().tobytes()
