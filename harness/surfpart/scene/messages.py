"""Scene errors and their messages: SceneError, where a value came from
(Ctx), and values written as TOML would write them."""
import datetime
import difflib
import json
import math

__all__ = ["SceneError", "Ctx", "fmt", "typename", "bnum", "unknown_key"]


class SceneError(ValueError):
    """An invalid scene. str(exc) names the file, the dotted key and what
    is wrong; `path` and `key` (None when not about one key) are kept."""

    def __init__(self, message, path=None, key=None):
        super().__init__(message)
        self.path = path
        self.key = key



def fmt(v, limit=8):
    """A value as TOML would write it (for messages)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (list, tuple)):
        items = [fmt(x, limit) for x in v[:limit]]
        if len(v) > limit:
            items.append(f"... ({len(v)} items)")
        return "[" + ", ".join(items) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {fmt(x, limit)}" for k, x in list(v.items())[:limit]) + "}"
    return str(v)


def typename(v):
    if isinstance(v, bool):
        return "a boolean"
    if isinstance(v, int):
        return "an integer"
    if isinstance(v, float):
        return "a float"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "an array"
    if isinstance(v, dict):
        return "a table"
    if isinstance(v, (datetime.date, datetime.time, datetime.datetime)):
        return "a date/time"
    return type(v).__name__


def bnum(x):
    if isinstance(x, float) and x.is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(x) if isinstance(x, float) else str(x)


class Ctx:
    """Where a value came from, for messages; all_keys: every dotted key
    of the schema, for "did you mean" across sections."""

    def __init__(self, path, override_keys=(), all_keys=()):
        self.path = path
        self.override_keys = set(override_keys)
        self.all_keys = list(all_keys)

    def error(self, key, message):
        suffix = ""
        if key is not None and any(key == k or key.startswith(k + ".") or key.startswith(k + "[")
                                   or k.startswith(key + ".") for k in self.override_keys):
            suffix = " (set by an override)"
        return SceneError(f"{self.path}: {message}{suffix}", self.path, key)

    def bad(self, key, value, problem):
        return self.error(key, f"{key} = {fmt(value)}: {problem}")



def unknown_key(ctx, key, known, section=None):
    """SceneError for an unknown key, with the closest known one."""
    leaf = key.split(".")[-1]
    cand = difflib.get_close_matches(leaf, known, n=1, cutoff=0.6)
    if cand:
        prefix = key[:len(key) - len(leaf)]
        sugg = prefix + cand[0]
    else:
        same = [k for k in ctx.all_keys if k.split(".")[-1] == leaf]
        if not same:
            same = difflib.get_close_matches(key, ctx.all_keys, n=1, cutoff=0.75)
        sugg = same[0] if same else None
    what = section or "key"
    return ctx.error(key, f"unknown {what} '{key}'" + (f" (did you mean '{sugg}'?)" if sugg else
                                                       f" (known: {', '.join(known)})"))
