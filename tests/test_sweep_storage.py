"""Tests of fapa.sweep.storage: part files written and read back, the format before ``replan``."""

import pyarrow as pa
import pyarrow.parquet as pq

from fapa.sweep import expand_cases, parse_spec
from fapa.sweep.storage import read_rows, run_row, schema, write_part

RESULT = {"outcome": "completed", "reason": "", "summary": None, "wall_time_s": 0.1, "worker": "w"}


def _cases():
    base = {"scenes": ["empty"], "directions": 1, "times": [4.5], "magnitudes": [1.0]}
    return expand_cases(parse_spec({**base, "adapt": ["f-fapa"], "replan": [True, False]}))


def test_a_part_file_reads_back_with_its_replanning(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    for case in _cases():
        write_part(runs, run_row(case, 1.0, RESULT, None), {})
    rows = read_rows(tmp_path)
    assert sorted(r["replan"] for r in rows) == [False, True]


def test_a_part_file_from_before_replan_reads_as_replanning(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    on, off = _cases()
    write_part(runs, run_row(off, 1.0, RESULT, None), {})
    # the previous format: the same columns without ``replan``
    row = run_row(on, 1.0, RESULT, None)
    del row["replan"]
    old = schema().remove(schema().get_field_index("replan"))
    pq.write_table(pa.Table.from_pylist([row], schema=old), runs / f"part-{row['run_id']}.parquet")
    rows = {r["run_id"]: r for r in read_rows(tmp_path)}
    assert rows[on.run_id(1.0)]["replan"] is True and rows[off.run_id(1.0)]["replan"] is False
    assert not (runs / "corrupt").exists()
