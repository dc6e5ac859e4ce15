"""Checks that the Parquet files of a sweep's results folder read and filter with pyarrow (and
pandas where it is installed) at default settings. Run by tests/suite/parquet_clients.rs:

    python3 tests/parquet_clients.py RESULTS_FOLDER ROWS

Text columns must be Arrow `string` (pyarrow's sort_by, take and filter do not support
`string_view`), the units must be in the Arrow schema's metadata, `seed` must be uint64, and
`pyarrow.dataset.dataset(RESULTS_FOLDER/chunks)` must read the chunk files as one table while
a chunk is being written (the Rust test leaves a temporary file of the writer there).
Prints `ok` and exits 0, or raises.
"""

import sys

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.dataset as ds
import pyarrow.parquet as pq

folder, rows = sys.argv[1], int(sys.argv[2])

for path in [f"{folder}/runs.parquet", f"{folder}/chunks/chunk-000000.parquet"]:
    table = pq.read_table(path)
    schema = table.schema
    for field in schema:
        assert not pa.types.is_string_view(field.type), f"{path}: {field.name} is {field.type}"
    assert schema.field("controller").type == pa.string(), schema.field("controller").type
    assert schema.field("status").type == pa.string(), schema.field("status").type
    assert schema.field("seed").type == pa.uint64(), schema.field("seed").type
    meta = schema.metadata or {}
    assert meta.get(b"ffsweep.unit.peak_contact_force_N") == b"N", (path, meta)
    assert meta.get(b"ffsweep.unit.final_base_rate_x_degps") == b"deg/s", (path, meta)
    for field in schema:
        assert f"ffsweep.unit.{field.name}".encode() in meta, f"{path}: no unit for {field.name}"

table = pq.read_table(f"{folder}/runs.parquet")
assert table.num_rows == rows, (table.num_rows, rows)
prismatic = table.filter(pc.field("controller") == "prismatic")
assert 0 < prismatic.num_rows < rows, prismatic.num_rows
assert set(prismatic.column("controller").to_pylist()) == {"prismatic"}
by_controller = table.sort_by([("controller", "ascending"), ("instance_id", "ascending")])
assert by_controller.column("controller")[0].as_py() == "model_based"
assert table.take([0, 1]).num_rows == 2

dataset = ds.dataset(f"{folder}/chunks", format="parquet")
read = dataset.to_table()
assert read.num_rows == rows, (read.num_rows, rows)
assert dataset.to_table(filter=pc.field("controller") == "prismatic").num_rows == prismatic.num_rows

try:
    import pandas
except ImportError:
    pandas = None
if pandas is not None:
    frame = pandas.read_parquet(f"{folder}/runs.parquet")
    assert len(frame[frame.controller == "prismatic"]) == prismatic.num_rows

print("ok")
