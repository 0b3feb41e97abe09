#!/usr/bin/env python3
"""Open a play-data folder with a Parquet reader that is not ours (pyarrow) and check it
against its sidecar: row count, column names and count, and a few values.

    make setup-test   # installs pyarrow into third_party/python
    python3 scripts/check-parquet.py out/play
"""
import json
import sys
from pathlib import Path

# `make setup-test` installs pyarrow into the repository's third_party/python.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "third_party" / "python"))
try:
    import pyarrow.parquet as pq
except ImportError:
    sys.exit("pyarrow is not installed: run `make setup-test` (scripts/setup-pyarrow.sh), or pip install pyarrow")

folder = Path(sys.argv[1] if len(sys.argv) > 1 else "out/play")
sidecar = json.loads((folder / "play.json").read_text())
table = pq.read_table(folder / sidecar["data_file"])
names = sidecar["meta"]["layout"]["names"]
want = ["episode", "t"] + [f"obs.{n}" for n in names] + [f"act.{k}" for k in range(len(sidecar["meta"]["action_low"]))]
assert table.num_rows == sidecar["rows"], (table.num_rows, sidecar["rows"])
assert table.column_names == want, (table.column_names, want)
episodes = table.column("episode").to_pylist()
assert episodes == sorted(episodes), "rows are grouped by episode"
print(f"{folder}: {table.num_rows} rows, {table.num_columns} columns "
      f"({len(names)} state, {len(want) - 2 - len(names)} action), {len(set(episodes))} episodes")
print("first row:", {c: table.column(c)[0].as_py() for c in table.column_names[:6]}, "...")
