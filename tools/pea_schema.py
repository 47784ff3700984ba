"""The pea message types as data, for the tools that put them into other people's
formats (tools/export_formats.py: MCAP, Parquet, MAT, CSV; tools/live.py: Foxglove).
Everything comes from the classes lcm-gen made of lcmtypes/ (package pea: their
__slots__, __typenames__ and __dimensions__) and from the field comments of the .lcm
files themselves (units), so a type or field added there appears without code here.

    types = pea_schema.pea_types()         # 8-byte fingerprint -> generated class
    pea_schema.json_schema(cls)            # JSON Schema (dict) of one type
    pea_schema.to_json(msg)                # the message as JSON-ready Python values
    pea_schema.field_docs(cls)             # field -> its .lcm comment ("[m] ...")

JSON has no NaN or infinity: a non-finite double or float is the string "NaN",
"Infinity" or "-Infinity" (what JavaScript's Number() and Python's float() read
back); every other value keeps its JSON type (integers stay integers, 1.0 stays a
float)."""
import math
import os
import re
import struct

LCMTYPES_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "lcmtypes")

INTEGER_TYPES = ("int8_t", "int16_t", "int32_t", "int64_t", "byte")
FLOAT_TYPES = ("float", "double")


def pea_types(package="pea"):
    """Fingerprint (8 bytes) -> generated class, for every type of the package."""
    import importlib
    pkg = importlib.import_module(package)
    types = {}
    for name in dir(pkg):
        cls = getattr(pkg, name)
        if isinstance(cls, type) and hasattr(cls, "_get_packed_fingerprint"):
            types[cls._get_packed_fingerprint()] = cls
    return types


# The packages of the types' earlier definitions (lcmtypes/legacy), oldest first.
LEGACY_PACKAGES = ("pea_v1", "pea_v2", "pea_v3", "pea_v4")


def pea_types_all_generations():
    """pea_types() of today's package and of every legacy one found: logs written before a
    type changed decode in the type they were written with (its fingerprint is its own)."""
    types = {}
    for package in LEGACY_PACKAGES:
        try:
            types.update(pea_types(package))
        except ImportError:
            continue
    types.update(pea_types())
    return types


def type_name(cls):
    """'pea.sensor_t': the package and the struct name, as lcm-gen names them."""
    return f"{cls.__module__.split('.')[0]}.{cls.__name__}"


def fields(cls):
    """(field, lcm type name, dimensions or None) of cls, in the .lcm order."""
    return list(zip(cls.__slots__, cls.__typenames__, cls.__dimensions__))


_docs_cache = {}


def field_docs(cls):
    """Field -> the comment after it in lcmtypes/<type>.lcm, plus "" -> the struct's
    own comment; {} when the .lcm file is not there (an installed package)."""
    if cls.__name__ in _docs_cache:
        return _docs_cache[cls.__name__]
    docs = {}
    path = os.path.join(LCMTYPES_DIR, cls.__name__ + ".lcm")
    if os.path.exists(path):
        with open(path) as f:
            text = f.read()
        head = re.search(r"((?://[^\n]*\n\s*)+)struct\s+" + re.escape(cls.__name__), text)
        if head:
            docs[""] = " ".join(line.strip()[2:].strip() for line in head.group(1).splitlines() if line.strip())
        for m in re.finditer(r"^\s*\w+\s+(\w+)\s*(?:\[[^\]]*\])*\s*;[ \t]*//[ \t]*(.*)$", text, flags=re.M):
            docs[m.group(1)] = m.group(2).strip()
    _docs_cache[cls.__name__] = docs
    return docs


def _scalar_schema(typename):
    if typename in INTEGER_TYPES:
        return {"type": "integer"}
    if typename in FLOAT_TYPES:
        return {"type": "number"}
    if typename == "boolean":
        return {"type": "boolean"}
    if typename == "string":
        return {"type": "string"}
    raise ValueError(f"nested LCM type {typename}: not used by pea's types, not supported")


def json_schema(cls):
    """JSON Schema (draft 2020-12) of the type: an object with every field required;
    arrays are arrays (one level per dimension); descriptions from the .lcm file."""
    docs = field_docs(cls)
    props = {}
    for name, typename, dims in fields(cls):
        s = _scalar_schema(typename)
        for _ in dims or ():
            s = {"type": "array", "items": s}
        doc = docs.get(name, "")
        if typename in FLOAT_TYPES:
            doc = (doc + " " if doc else "") + '(not finite: the string "NaN", "Infinity" or "-Infinity")'
        if doc:
            s["description"] = doc
        props[name] = s
    schema = {"$schema": "https://json-schema.org/draft/2020-12/schema", "title": type_name(cls),
              "type": "object", "properties": props, "required": list(cls.__slots__)}
    if docs.get(""):
        schema["description"] = docs[""]
    return schema


def json_value(value):
    """One field's value as JSON takes it (see the module's note on non-finite floats)."""
    if isinstance(value, float) and not math.isfinite(value):
        return "NaN" if math.isnan(value) else ("Infinity" if value > 0 else "-Infinity")
    if isinstance(value, (list, tuple)):
        return [json_value(v) for v in value]
    if isinstance(value, (bytes, bytearray)):
        return list(value)
    return value


def to_json(msg):
    """The message as a dict of JSON-ready values, fields in .lcm order."""
    return {f: json_value(getattr(msg, f)) for f in msg.__slots__}


class SeqGaps:
    """Messages missing on one channel, counted from the seq of each sender (every pea
    type starts utime, seq, source_id): a gap of n between two seqs of one sender is n lost."""

    def __init__(self):
        self.last = {}    # source_id -> last seq
        self.lost = 0

    def add(self, data):
        """Counts one encoded message; its source_id (None when too short to have one)."""
        if len(data) < 28:
            return None
        seq, source = struct.unpack_from(">qi", data, 16)
        last = self.last.get(source)
        if last is not None and seq > last + 1:
            self.lost += seq - last - 1
        self.last[source] = seq
        return source
