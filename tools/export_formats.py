"""Writers of decoded pea messages into the formats other tools read, each with the
format's own library. All share one interface (tools/export_log.py drives them):

    w = export_formats.WRITERS[fmt](out)   # csv, parquet: out is a folder; mcap, mat: a file
    w.write(channel, cls, log_timestamp_us, msg)   # in log order
    w.close()                              # prints "<fmt>: <path>: ..." per file written

Types follow lcmtypes/ through tools/pea_schema.py (no field is named here):
- csv: <dir>/<channel>.csv, columns log_timestamp_us then the fields; cells exact
  (integers in decimal, floats as Python repr: shortest exact form, nan, inf;
  booleans 1/0; arrays as JSON).
- mcap (package mcap): one file, a channel per LCM channel, message encoding json with
  the type's JSON Schema (schema encoding jsonschema; Foxglove and PlotJuggler open
  it); log time = the logger's receive time, sequence = the message's count on its
  channel.
- parquet (package pyarrow): <dir>/<channel>.parquet, one column per field in its own
  Arrow type (int8 .. int64, float32, float64, bool, string; arrays as lists) after
  log_timestamp_us; each field's .lcm comment in the column's metadata.
- mat (package scipy, MAT 5): one struct per channel, a column per field in its own
  class (int8 .. int64, double, single; booleans uint8 0/1, as MAT 5 from scipy has
  no logical), strings and arrays as cell arrays.
A second type on one channel goes to <channel>.<type> (csv, parquet; mat: _<type>)."""
import collections
import csv
import json
import os
import re

import pea_schema


def safe(name):
    return re.sub(r"[^A-Za-z0-9_.-]", "_", name)


class _PerChannel:
    """Names one output per (channel, type) and counts its rows."""

    def __init__(self):
        self.first_type = {}                 # channel -> first type name seen on it
        self.rows = collections.Counter()    # (channel, type name) -> rows written

    def name(self, channel, cls, sep="."):
        first = self.first_type.setdefault(channel, cls.__name__)
        return safe(channel) + ("" if first == cls.__name__ else sep + cls.__name__)


def csv_cell(value):
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple, bytes, bytearray)):
        return json.dumps(pea_schema.json_value(value))
    return str(value)


class CsvWriter(_PerChannel):
    def __init__(self, out_dir):
        super().__init__()
        self.out_dir = out_dir
        self.files = {}      # (channel, type) -> (file, csv writer, file name)
        os.makedirs(out_dir, exist_ok=True)

    def write(self, channel, cls, timestamp_us, msg):
        key = (channel, cls.__name__)
        if key not in self.files:
            name = self.name(channel, cls) + ".csv"
            f = open(os.path.join(self.out_dir, name), "w", newline="")
            w = csv.writer(f)
            w.writerow(["log_timestamp_us"] + list(cls.__slots__))
            self.files[key] = (f, w, name)
        _, w, _ = self.files[key]
        w.writerow([str(timestamp_us)] + [csv_cell(getattr(msg, field)) for field in cls.__slots__])
        self.rows[key] += 1

    def close(self):
        for key, (f, _, name) in sorted(self.files.items()):
            f.close()
            print(f"csv: {os.path.join(self.out_dir, name)}: {self.rows[key]} rows ({key[1]})")


class McapWriter(_PerChannel):
    def __init__(self, path):
        from mcap.writer import Writer
        super().__init__()
        self.path = path
        os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
        self.stream = open(path, "wb")
        self.writer = Writer(self.stream)
        self.writer.start(profile="", library="pea-hil tools/export_formats.py")
        self.schemas, self.channels = {}, {}

    def write(self, channel, cls, timestamp_us, msg):
        key = (channel, cls.__name__)
        if key not in self.channels:
            tname = pea_schema.type_name(cls)
            if tname not in self.schemas:
                self.schemas[tname] = self.writer.register_schema(
                    name=tname, encoding="jsonschema", data=json.dumps(pea_schema.json_schema(cls)).encode())
            self.channels[key] = self.writer.register_channel(
                topic=self.name(channel, cls), message_encoding="json", schema_id=self.schemas[tname],
                metadata={"lcm_channel": channel, "lcm_type": tname})
        data = json.dumps(pea_schema.to_json(msg), allow_nan=False, separators=(",", ":")).encode()
        t_ns = timestamp_us * 1000
        self.writer.add_message(self.channels[key], log_time=t_ns, publish_time=t_ns, data=data,
                                sequence=self.rows[key] & 0xFFFFFFFF)
        self.rows[key] += 1

    def close(self):
        self.writer.finish()
        self.stream.close()
        total = sum(self.rows.values())
        print(f"mcap: {self.path}: {total} messages on {len(self.channels)} channels, "
              f"{len(self.schemas)} JSON schemas")


def arrow_type(typename, dims):
    import pyarrow as pa
    t = {"int8_t": pa.int8(), "int16_t": pa.int16(), "int32_t": pa.int32(), "int64_t": pa.int64(),
         "byte": pa.uint8(), "float": pa.float32(), "double": pa.float64(), "boolean": pa.bool_(),
         "string": pa.string()}[typename]
    for _ in dims or ():
        t = pa.list_(t)
    return t


def arrow_schema(cls):
    import pyarrow as pa
    docs = pea_schema.field_docs(cls)
    cols = [pa.field("log_timestamp_us", pa.int64(), nullable=False,
                     metadata={"description": "[us] the logger's receive time"})]
    for name, typename, dims in pea_schema.fields(cls):
        meta = {"lcm_type": typename + "".join(f"[{d}]" for d in dims or ())}
        if docs.get(name):
            meta["description"] = docs[name]
        cols.append(pa.field(name, arrow_type(typename, dims), nullable=False, metadata=meta))
    return pa.schema(cols, metadata={"lcm_type": pea_schema.type_name(cls)})


class ParquetWriter(_PerChannel):
    ROW_GROUP = 65536   # rows kept before a row group is written: bounds memory on long logs

    def __init__(self, out_dir):
        super().__init__()
        self.out_dir = out_dir
        os.makedirs(out_dir, exist_ok=True)
        self.open = {}   # (channel, type) -> [pq writer, schema, columns (lists), file name]

    def write(self, channel, cls, timestamp_us, msg):
        import pyarrow.parquet as pq
        key = (channel, cls.__name__)
        if key not in self.open:
            schema = arrow_schema(cls).with_metadata({"lcm_type": pea_schema.type_name(cls), "lcm_channel": channel})
            name = self.name(channel, cls) + ".parquet"
            self.open[key] = [pq.ParquetWriter(os.path.join(self.out_dir, name), schema), schema,
                              [[] for _ in schema], name]
        entry = self.open[key]
        cols = entry[2]
        cols[0].append(timestamp_us)
        for col, field in zip(cols[1:], cls.__slots__):
            col.append(getattr(msg, field))
        self.rows[key] += 1
        if len(cols[0]) >= self.ROW_GROUP:
            self._flush(entry)

    @staticmethod
    def _flush(entry):
        import pyarrow as pa
        writer, schema, cols, _ = entry
        if cols[0]:
            writer.write_table(pa.Table.from_arrays([pa.array(c, type=f.type) for c, f in zip(cols, schema)],
                                                    schema=schema))
        entry[2] = [[] for _ in schema]

    def close(self):
        for key, entry in sorted(self.open.items()):
            self._flush(entry)
            entry[0].close()
            print(f"parquet: {os.path.join(self.out_dir, entry[3])}: {self.rows[key]} rows ({key[1]})")


def mat_name(name):
    """A MATLAB variable name: letters, digits and _, a letter first, at most 63 characters."""
    name = re.sub(r"[^A-Za-z0-9_]", "_", name)
    return (name if name[:1].isalpha() else "c_" + name)[:63]


class MatWriter(_PerChannel):
    DTYPES = {"int8_t": "int8", "int16_t": "int16", "int32_t": "int32", "int64_t": "int64", "byte": "uint8",
              "float": "float32", "double": "float64", "boolean": "uint8"}

    def __init__(self, path):
        super().__init__()
        self.path = path
        self.columns = {}   # (channel, type) -> (variable name, cls, [log_timestamp_us], [column per field])

    def write(self, channel, cls, timestamp_us, msg):
        key = (channel, cls.__name__)
        if key not in self.columns:
            self.columns[key] = (mat_name(self.name(channel, cls, sep="_")), cls, [], [[] for _ in cls.__slots__])
        _, _, stamps, cols = self.columns[key]
        stamps.append(timestamp_us)
        for col, field in zip(cols, cls.__slots__):
            col.append(getattr(msg, field))
        self.rows[key] += 1

    def _column(self, values, typename, dims):
        import numpy as np
        if dims is None and typename != "string":
            return np.array(values, dtype=self.DTYPES[typename])
        cell = np.empty(len(values), dtype=object)
        for i, v in enumerate(values):
            cell[i] = v if typename == "string" and dims is None else np.array(
                v, dtype=object if typename == "string" else self.DTYPES[typename])
        return cell

    def close(self):
        import numpy as np
        import scipy.io
        out = {}
        for key, (var, cls, stamps, cols) in sorted(self.columns.items()):
            s = {"log_timestamp_us": np.array(stamps, dtype="int64")}
            for col, (field, typename, dims) in zip(cols, pea_schema.fields(cls)):
                s[field] = self._column(col, typename, dims)
            out[var] = s
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        scipy.io.savemat(self.path, out, long_field_names=True, do_compression=True, oned_as="column")
        for key, (var, *_rest) in sorted(self.columns.items()):
            print(f"mat: {self.path}: {var}: {self.rows[key]} rows ({key[1]})")


WRITERS = {"csv": CsvWriter, "mcap": McapWriter, "parquet": ParquetWriter, "mat": MatWriter}
# Where a format goes when no --out is given: beside the (first) log.
DEFAULT_OUT = {"csv": "{stem}_csv", "mcap": "{stem}.mcap", "parquet": "{stem}_parquet", "mat": "{stem}.mat"}
