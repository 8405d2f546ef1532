"""The readers of LAMMPS's files (lammps_heap.outputs): one block splitter per format, and
the tables read from its blocks."""

from __future__ import annotations

import numpy as np

from lammps_heap.outputs import iter_contacts, iter_dump, split_blocks

HEADER = "ITEM: BOX BOUNDS pp fm ff\n0 10\n0 20\n-0.66 0.66\n"


def _frame(step: int, rows: list[str], item: str = "ATOMS id type x ix vx") -> str:
    kind = "NUMBER OF ATOMS" if item.startswith("ATOMS") else "NUMBER OF ENTRIES"
    return f"ITEM: TIMESTEP\n{step}\nITEM: {kind}\n{len(rows)}\n{HEADER}ITEM: {item}\n" + "".join(
        f"{r}\n" for r in rows
    )


def test_a_dump_is_read_frame_by_frame_sorted_by_id_with_integer_ids(tmp_path):
    text = _frame(100, ["2 1 0.25 -1 1e-7", "1 2 0.125 0 0"]) + _frame(200, ["1 2 0.5 0 0"])
    path = tmp_path / "grains.dump"
    # a last frame cut short by a crash (its last line without a newline) is left out
    path.write_text(text + _frame(300, ["1 2 0.5 0 0", "2 1 0.7 3 1"])[:-3])
    frames = list(iter_dump(path))
    assert [s for s, _ in frames] == [100, 200]
    first = frames[0][1]
    assert list(first.columns) == ["id", "type", "x", "ix", "vx"]
    assert first["id"].tolist() == [1, 2] and first["ix"].tolist() == [0, -1]
    assert first["id"].dtype.kind == "i" and first["x"].dtype == np.float64
    assert first["vx"].tolist() == [0.0, 1e-7]  # the values as written, float64
    # the splitter sees the same frames and keeps their lines as written
    _, blocks = split_blocks(path.read_text(), "dump")
    assert [s for s, _ in blocks] == [100, 200]
    assert "".join(blocks[0][1]) + "".join(blocks[1][1]) == text
    empty = tmp_path / "empty.dump"
    empty.write_text("")
    assert list(iter_dump(empty)) == []


def test_a_contact_dump_is_read_with_the_same_frame_reader(tmp_path):
    item = "ENTRIES index c_p[1] c_p[2] " + " ".join(f"c_f[{k}]" for k in range(1, 10))
    rows = ["1 3 7 " + " ".join(["0.5"] * 9), "2 4 8 " + " ".join(["-1"] * 9)]
    path = tmp_path / "contacts.dump"
    path.write_text(_frame(1000, rows, item) + _frame(2000, rows[:1], item))
    frames = dict(iter_contacts(path))
    assert list(frames) == [1000, 2000]
    assert frames[1000]["id_i"].tolist() == [3, 4] and frames[1000]["ftz"].tolist() == [0.5, -1]
