"""Keys and values renamed so that one concept has one name in TOML, Python, the log and the
docs.  A scenario file with old names gets one line naming every new one (and
``crm-cosim migrate FILE`` rewrites them); a log written before the rename is read with
its old names translated (`migrate`)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

#: table kind -> {old key: new key}
KEYS = {
    "model": {"order": "poly_order", "coefficients": "decomposition",
              "regression": "optimizer", "qr_tolerance": "qr_tol",
              "derivative": "differentiation"},
    "target": {"tolerance": "reach_distance", "repeat": "cycle"},
    "seeds": {"model": "random_state"},
}

#: (table kind, new key) -> {old value: new value}
VALUES = {
    ("model", "decomposition"): {"inverse_distance": "idw", "sparse": "lasso"},
    ("target", "goal"): {"max": "highest", "min": "lowest"},
}


def _tables(data: dict[str, Any]) -> Iterator[tuple[str, str, dict[str, Any]]]:
    """(kind, key path, table) of every model and target table of raw scenario data."""
    def table(value: Any) -> dict[str, Any] | None:
        return value if isinstance(value, dict) else None

    seeds = table(data.get("seeds"))
    if seeds is not None:
        yield "seeds", "seeds", seeds
    models = [("model", table(data.get("model")))]
    models += [(f"models.{name}", table(spec))
               for name, spec in (table(data.get("models")) or {}).items()]
    for path, spec in models:
        if spec is not None:
            yield "model", path, spec
    controllers = [("controller", table(data.get("controller")))]
    controllers += [(f"controllers.{name}", table(spec))
                    for name, spec in (table(data.get("controllers")) or {}).items()]
    for path, spec in controllers:
        target = table((spec or {}).get("target"))
        where = f"{path}.target"
        while target is not None:
            yield "target", where, target
            target, where = table(target.get("then")), f"{where}.then"


def renamed(data: dict[str, Any]) -> list[tuple[str, str]]:
    """Every old name in raw scenario data: ``(key path, message)`` pairs, in file order."""
    found = []
    for kind, path, table in _tables(data):
        for old, new in KEYS[kind].items():
            if old in table:
                found.append((f"{path}.{old}", f"renamed to {new!r}"))
        for (value_kind, key), values in VALUES.items():
            if value_kind != kind:
                continue
            # the value may still sit under the key's old name
            names = [key] + [o for o, n in KEYS[kind].items() if n == key]
            for name in names:
                value = table.get(name)
                if isinstance(value, str) and value in values:
                    found.append((f"{path}.{name}",
                                  f"{value!r} is now called {values[value]!r}"))
    return found


def migrate(data: dict[str, Any]) -> dict[str, Any]:
    """Raw scenario data with every old name replaced by its new one (in place; also a
    ``tomlkit`` document, whose comments and layout stay)."""
    for kind, _, table in _tables(data):
        for old, new in KEYS[kind].items():
            if old in table and new not in table:
                table[new] = table.pop(old)
        for (value_kind, key), values in VALUES.items():
            value = table.get(key)
            if value_kind == kind and isinstance(value, str) and value in values:
                table[key] = values[value]
    return data
