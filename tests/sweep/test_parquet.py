"""The Parquet (and CSV) output of `gimbald sweep`, read with pyarrow and pandas: what a user of
the results relies on (column names, Arrow types, one row per run in run order, the grid of the
spec, the allowed labels, file metadata) and that sharding does not change the results.

Environment (scripts/sweep_check.sh sets it):
  SWEEP_SPEC     the sweep spec both runs used (tests/sweep/basin.json)
  SWEEP_ONE      `sweep merge` of the run as a single shard
  SWEEP_SHARDED  `sweep merge` of the run as 3 shards
  SWEEP_PARTS    the directory of those 3 part files (part-0.parquet .. part-2.parquet)
  SWEEP_CSV      `sweep merge --format csv` of the same 3 part files
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import math
import os
import re
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest


def env_path(name: str) -> Path:
    value = os.environ.get(name)
    if not value:
        pytest.fail(f"{name} is not set (run these tests through scripts/sweep_check.sh)")
    return Path(value)


SPEC_PATH = env_path("SWEEP_SPEC")
SPEC = json.loads(SPEC_PATH.read_text())
ONE = env_path("SWEEP_ONE")
SHARDED = env_path("SWEEP_SHARDED")
PARTS = env_path("SWEEP_PARTS")
CSV = env_path("SWEEP_CSV")

STATUSES = {"ok", "diverged", "work_limit", "failed"}
EQUILIBRIUM_KINDS = {"stable", "saddle", "unstable", "degenerate"}
METRICS = [
    "final_t",
    "final_theta",
    "final_phi",
    "final_theta_dot",
    "final_phi_dot",
    "final_error",
    "settling_time",
    "overshoot_theta",
    "overshoot_phi",
    "rise_time_theta",
    "rise_time_phi",
    "peak_torque_theta",
    "peak_torque_phi",
    "saturated_time_theta",
    "saturated_time_phi",
    "control_energy",
]
META_SHA = b"gimbald.sweep.spec_sha256"
META_SHARD = b"gimbald.sweep.shard"
META_RUNS = b"gimbald.sweep.runs"


# --- what the spec says ---------------------------------------------------------------------


def spacing(ls: dict, log: bool) -> list[float]:
    """`num` values from `start` to `stop` (without `stop` when `endpoint` is false), evenly
    spaced (numpy.linspace's definition) or evenly spaced in their logarithm."""
    start, stop, num = float(ls["start"]), float(ls["stop"]), int(ls["num"])
    endpoint = bool(ls.get("endpoint", True))
    assert num >= 1, ls
    div = (num - 1) if endpoint else num
    if div == 0:
        return [start]
    if log:
        values = [start * (stop / start) ** (i / div) for i in range(num)]
    else:
        step = (stop - start) / div
        values = [start + i * step for i in range(num)]
    values[0] = start
    if endpoint:
        values[-1] = stop
    return values


def axis_values(axis: dict) -> list:
    """The values of one axis, computed here from the spec."""
    if "linspace" in axis:
        return spacing(axis["linspace"], log=False)
    if "logspace" in axis:
        return spacing(axis["logspace"], log=True)
    if "values" in axis:
        return list(axis["values"])
    pytest.fail(f"this test does not know how to compute the values of axis {axis}")


def tolerance(axis: dict, values: list) -> float:
    """How far a value may be from the one computed here: the order of the floating-point
    operations may differ by a few ulps (more for logspace, through exp and log)."""
    scale = max(abs(v) for v in values) or 1.0
    return (1e-12 * scale) if "logspace" in axis else 4 * math.ulp(scale)


AXES = [(a["path"], axis_values(a)) for a in SPEC["axes"]]
TOLERANCE = {a["path"]: tolerance(a, v) for a, (_, v) in zip(SPEC["axes"], AXES)}
RULE = SPEC.get("combine", {}).get("rule", "product")
if RULE == "product":
    # every combination, the first axis varying slowest (as itertools.product)
    GRID = list(itertools.product(*[range(len(v)) for _, v in AXES]))
elif RULE == "zip":
    lengths = {len(v) for _, v in AXES}
    assert len(lengths) == 1, f"zip needs axes of one length, got {lengths}"
    GRID = [(i,) * len(AXES) for i in range(lengths.pop())]
else:
    pytest.fail(f"this test knows the combine rules product and zip, not {RULE!r}")
RUNS = len(GRID)
AXIS_COLUMNS = [path for path, _ in AXES if path != "seed"]

# The documented columns, in order, with their exact Arrow types.
COLUMNS = (
    [("run", pa.uint64()), ("seed", pa.uint64())]
    + [(path, pa.float64()) for path in AXIS_COLUMNS]
    + [("status", pa.string())]
    + [(m, pa.float64()) for m in METRICS]
    + [("equilibrium", pa.int32()), ("equilibrium_kind", pa.string())]
    + [("message", pa.string())]
)
NAMES = [name for name, _ in COLUMNS]
NULLABLE = set(METRICS) | {"equilibrium", "equilibrium_kind", "message"}
NOT_NULL = ["run", "seed", *AXIS_COLUMNS, "status"]


def part_files() -> list[Path]:
    return sorted(PARTS.glob("part-*.parquet"))


@pytest.fixture(scope="module")
def one() -> pa.Table:
    return pq.read_table(ONE)


@pytest.fixture(scope="module")
def sharded() -> pa.Table:
    return pq.read_table(SHARDED)


def meta(path: Path) -> dict[bytes, bytes]:
    return pq.read_metadata(path).metadata or {}


def spec_sha(path: Path) -> str:
    return meta(path)[META_SHA].decode()


# --- schema ---------------------------------------------------------------------------------


def column_difference(what: str, names: list[str]) -> str:
    extra = [n for n in names if n not in NAMES]
    missing = [n for n in NAMES if n not in names]
    if extra or missing:
        return f"{what}: columns not documented: {extra}; documented columns missing: {missing}"
    return f"{what}: columns in another order: {names}, expected {NAMES}"


@pytest.mark.parametrize("which", ["one", "sharded", "parts"])
def test_columns_and_arrow_types(which):
    files = {"one": [ONE], "sharded": [SHARDED], "parts": part_files()}[which]
    assert files, f"no files for {which}"
    for path in files:
        schema = pq.read_schema(path)
        assert schema.names == NAMES, column_difference(path.name, schema.names)
        for name, arrow_type in COLUMNS:
            got = schema.field(name).type
            assert got == arrow_type, f"{path.name}: column {name} is {got}, expected {arrow_type}"
        for name in NULLABLE:
            assert schema.field(name).nullable, f"{path.name}: column {name} should be nullable"


def test_pandas_reads_the_documented_dtypes():
    # numpy-backed (pandas' default): integers and floats as numpy dtypes; the int32 column
    # with nulls becomes float64 there, so check it with the nullable backend.
    df = pd.read_parquet(SHARDED)
    assert list(df.columns) == NAMES, column_difference("pandas", list(df.columns))
    assert df["run"].dtype == np.uint64
    assert df["seed"].dtype == np.uint64
    for name in AXIS_COLUMNS + METRICS:
        assert df[name].dtype == np.float64, (name, df[name].dtype)
    nullable = pd.read_parquet(SHARDED, dtype_backend="numpy_nullable")
    assert str(nullable["run"].dtype) == "UInt64"
    assert str(nullable["seed"].dtype) == "UInt64"
    assert str(nullable["equilibrium"].dtype) == "Int32"
    for name in AXIS_COLUMNS + METRICS:
        assert str(nullable[name].dtype) == "Float64", (name, nullable[name].dtype)
    for name in ["status", "equilibrium_kind"]:
        assert pd.api.types.is_string_dtype(nullable[name].dtype), (name, nullable[name].dtype)
    assert len(df) == RUNS


@pytest.mark.parametrize("which", ["one", "sharded"])
def test_no_nulls_where_every_run_has_a_value(which):
    table = pq.read_table({"one": ONE, "sharded": SHARDED}[which])
    for name in NOT_NULL:
        assert table.column(name).null_count == 0, f"{which}: nulls in {name}"


# --- rows -----------------------------------------------------------------------------------


def test_runs_is_the_product_of_the_axis_lengths(one, sharded):
    lengths = [a["linspace"]["num"] if "linspace" in a else len(axis_values(a)) for a in SPEC["axes"]]
    assert RUNS == (math.prod(lengths) if RULE == "product" else lengths[0])
    assert one.num_rows == RUNS
    assert sharded.num_rows == RUNS
    for path in (ONE, SHARDED, *part_files()):
        assert int(meta(path)[META_RUNS]) == RUNS, path.name


@pytest.mark.parametrize("which", ["one", "sharded"])
def test_run_is_0_to_runs_minus_1_in_order(which):
    table = pq.read_table({"one": ONE, "sharded": SHARDED}[which])
    runs = table.column("run").to_pylist()
    assert runs == list(range(RUNS))
    df = pd.read_parquet({"one": ONE, "sharded": SHARDED}[which])
    assert df["run"].is_monotonic_increasing and df["run"].is_unique
    assert int(df["run"].iloc[0]) == 0 and int(df["run"].iloc[-1]) == RUNS - 1


def nearest(values: list[float], x: float) -> int:
    return min(range(len(values)), key=lambda i: abs(values[i] - x))


def grid_indexes(table: pa.Table) -> list[tuple[int, ...]]:
    """For each row, the index in each axis of the value it holds (checked to be one of the
    spec's values, within TOLERANCE)."""
    columns = {path: table.column(path).to_pylist() for path, _ in AXES}
    out = []
    for r in range(table.num_rows):
        combo = []
        for path, values in AXES:
            x = columns[path][r]
            if path == "seed":
                assert x in values, f"row {r}: seed {x} is not one of the seed axis' values"
                combo.append(values.index(x))
                continue
            assert isinstance(x, float) and not math.isnan(x), f"row {r}: {path} is {x!r}"
            j = nearest(values, x)
            assert abs(values[j] - x) <= TOLERANCE[path], (
                f"row {r}: {path} = {x!r} is not a value of the axis (nearest {values[j]!r})"
            )
            combo.append(j)
        out.append(tuple(combo))
    return out


def test_axis_columns_hold_the_spec_grid(sharded):
    """Each axis column holds the spec's values (computed here from the spec), and the runs
    cover the combinations of the axes' values, each once."""
    combos = grid_indexes(sharded)
    assert len(combos) == len(set(combos)), "a combination of axis values appears twice"
    assert set(combos) == set(GRID)
    for k, (path, values) in enumerate(AXES):
        assert {c[k] for c in combos} == set(range(len(values))), f"{path}: values missing"


def test_run_index_follows_the_combination_order(sharded):
    """Run i is the i-th combination: for `product`, the first axis varies slowest."""
    combos = grid_indexes(sharded)
    for r, (got, want) in enumerate(zip(combos, GRID)):
        assert got == want, f"run {r} has the values of combination {got}, expected {want}"


def test_one_value_per_axis_combination_in_dataframe():
    df = pd.read_parquet(SHARDED)
    key = AXIS_COLUMNS + (["seed"] if any(p == "seed" for p, _ in AXES) else [])
    assert not df.duplicated(subset=key).any()
    for path, values in AXES:
        if path != "seed":
            assert df[path].nunique() == len(values), path


@pytest.mark.parametrize("which", ["one", "sharded"])
def test_status_and_equilibrium_kind_labels(which):
    df = pd.read_parquet({"one": ONE, "sharded": SHARDED}[which])
    assert set(df["status"].unique()) <= STATUSES, set(df["status"].unique()) - STATUSES
    kinds = set(df["equilibrium_kind"].dropna().unique())
    assert kinds <= EQUILIBRIUM_KINDS, kinds - EQUILIBRIUM_KINDS
    table = pq.read_table({"one": ONE, "sharded": SHARDED}[which])
    assert set(table.column("status").to_pylist()) <= STATUSES
    assert set(table.column("equilibrium_kind").to_pylist()) <= EQUILIBRIUM_KINDS | {None}


# --- sharding -------------------------------------------------------------------------------


def bitwise(table: pa.Table) -> pa.Table:
    """The table with each float64 column reinterpreted as its bit patterns (uint64, nulls kept):
    Table.equals on it is exact, where on floats it takes 0.0 == -0.0 and NaN != NaN."""
    columns = []
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        columns.append(col.view(pa.uint64()) if col.type == pa.float64() else col)
    return pa.table(columns, names=table.column_names)


def has_nan(table: pa.Table) -> bool:
    return any(
        pc.any(pc.is_nan(table.column(name))).as_py() is True
        for name in table.column_names
        if table.schema.field(name).type == pa.float64()
    )


def test_one_shard_and_three_shards_are_identical(one, sharded):
    assert one.schema.equals(sharded.schema, check_metadata=False)
    assert bitwise(one).equals(bitwise(sharded)), first_difference(one, sharded)
    # Table.equals itself, where no NaN makes it unequal to itself
    if not has_nan(one):
        assert one.equals(sharded), first_difference(one, sharded)


def first_difference(a: pa.Table, b: pa.Table) -> str:
    if a.num_rows != b.num_rows:
        return f"{a.num_rows} rows vs {b.num_rows}"
    for name in a.column_names:
        x, y = a.column(name).to_pylist(), b.column(name).to_pylist()
        for r, (u, v) in enumerate(zip(x, y)):
            if isinstance(u, float) and isinstance(v, float):
                same = struct.pack("<d", u) == struct.pack("<d", v)
            else:
                same = u == v
            if not same:
                return f"first difference: column {name}, row {r}: {u!r} vs {v!r}"
    return "no value differs (types or chunking?)"


def test_parts_partition_the_runs(one):
    parts = part_files()
    assert [p.name for p in parts] == [f"part-{i}.parquet" for i in range(3)], parts
    seen: list[int] = []
    for i, p in enumerate(parts):
        table = pq.read_table(p)
        runs = table.column("run").to_pylist()
        seen += runs
        # the rows of this shard are exactly the rows those runs have in the single-shard run
        rows = one.take(pa.array(runs, pa.uint64()))
        assert bitwise(table).equals(bitwise(rows)), f"{p.name}: " + first_difference(table, rows)
    assert sorted(seen) == list(range(RUNS)), "the parts do not hold every run exactly once"


# --- metadata -------------------------------------------------------------------------------


def test_part_metadata():
    shas = set()
    for i, p in enumerate(part_files()):
        m = meta(p)
        for key in (META_SHA, META_SHARD, META_RUNS):
            assert key in m, f"{p.name}: no {key.decode()} in the file metadata ({sorted(m)})"
        assert m[META_SHARD].decode() == f"{i}/3", (p.name, m[META_SHARD])
        assert int(m[META_RUNS]) == RUNS, (p.name, m[META_RUNS])
        shas.add(m[META_SHA].decode())
    assert len(shas) == 1, f"parts of one run disagree on the spec hash: {shas}"
    sha = shas.pop()
    assert re.fullmatch(r"[0-9a-f]{64}", sha), sha


@pytest.mark.parametrize("which", ["one", "sharded"])
def test_merged_metadata(which):
    path = {"one": ONE, "sharded": SHARDED}[which]
    m = meta(path)
    assert META_SHA in m, f"{path.name}: no {META_SHA.decode()} ({sorted(m)})"
    assert META_RUNS in m, f"{path.name}: no {META_RUNS.decode()} ({sorted(m)})"
    assert int(m[META_RUNS]) == RUNS
    assert re.fullmatch(r"[0-9a-f]{64}", m[META_SHA].decode()), m[META_SHA]
    if META_SHARD in m:
        assert re.fullmatch(r"[0-9]+/[0-9]+", m[META_SHARD].decode()), m[META_SHARD]
    # the same spec file gives the same hash, whatever the sharding
    assert spec_sha(path) == spec_sha(part_files()[0])


def test_spec_hash_does_not_depend_on_the_sharding():
    """Both runs of the same spec file carry the same hash. Whether it is of the file's bytes or
    of a canonical form of the spec is the CLI's choice: printed here, for the record."""
    sha = spec_sha(SHARDED)
    of_bytes = hashlib.sha256(SPEC_PATH.read_bytes()).hexdigest()
    print(f"spec_sha256 {sha} ({'the spec file bytes' if sha == of_bytes else 'not the file bytes'})")
    assert spec_sha(ONE) == sha


# --- CSV ------------------------------------------------------------------------------------


def test_csv_has_the_same_columns_and_rows():
    with open(CSV, newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == NAMES, column_difference("CSV header", rows[0])
    assert len(rows) - 1 == RUNS


def test_csv_reads_with_pandas_to_the_parquet_values(sharded):
    dtypes = {"run": "uint64", "seed": "uint64", "status": "str", "equilibrium_kind": "str", "equilibrium": "Int32", "message": "str"}
    dtypes.update({name: "float64" for name in AXIS_COLUMNS + METRICS})
    df = pd.read_csv(CSV, dtype=dtypes)
    assert list(df.columns) == NAMES, column_difference("CSV", list(df.columns))
    assert len(df) == RUNS
    for name in ["run", "seed"]:
        assert df[name].to_numpy().tolist() == sharded.column(name).to_pylist(), name
    for name in AXIS_COLUMNS + METRICS:
        want = sharded.column(name).to_numpy()  # nulls as NaN
        got = df[name].to_numpy(dtype=np.float64)
        differ = np.nonzero(np.isnan(got) != np.isnan(want))[0]
        assert differ.size == 0, (
            f"{name}: run {differ[0]} is {float(want[differ[0]])!r} in Parquet "
            f"(null: {sharded.column(name)[int(differ[0])].as_py() is None}) but {float(got[differ[0]])!r} "
            f"read from the CSV ({differ.size} such runs)"
        )
        ok = ~np.isnan(want)
        # exact round trip, bit for bit (so -0.0 stays -0.0)
        bad = np.nonzero(got[ok].view(np.uint64) != want[ok].view(np.uint64))[0]
        assert bad.size == 0, f"{name}: {got[ok][bad[0]]!r} in the CSV, {want[ok][bad[0]]!r} in Parquet"
    got = [None if pd.isna(v) else int(v) for v in df["equilibrium"]]
    assert got == sharded.column("equilibrium").to_pylist(), "equilibrium"
    for name in ["status", "equilibrium_kind"]:
        got = [None if pd.isna(v) else v for v in df[name]]
        assert got == sharded.column(name).to_pylist(), name


def test_csv_nulls_are_empty_fields(sharded):
    """A null is an empty field, anything else is a value (for the float columns, one that
    parses back to exactly the Parquet value)."""
    with open(CSV, newline="") as f:
        reader = csv.DictReader(f)
        records = list(reader)
    for name in sorted(NULLABLE):
        want = sharded.column(name).to_pylist()
        for r, (rec, w) in enumerate(zip(records, want)):
            field = rec[name]
            if w is None:
                assert field == "", f"{name} row {r}: null written as {field!r}"
            elif isinstance(w, float) and not math.isfinite(w):
                # NaN and infinities: test_csv_reads_with_pandas_to_the_parquet_values says
                # what pandas must read; an empty field is NaN to pandas too
                continue
            else:
                assert field != "", f"{name} row {r}: {w!r} written as an empty field"
                if isinstance(w, float):
                    assert struct.pack("<d", float(field)) == struct.pack("<d", w), (
                        f"{name} row {r}: {field!r} in the CSV, {w!r} in Parquet"
                    )
