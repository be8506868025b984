"""The shared readers: bounded JSON, defensive .npz, array checks, each error naming the file."""

import io
import json
import zipfile

import numpy as np
import pytest

from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.schema import Fields, check_array, json_depth, read_json, read_npz


def test_an_npz_with_a_pickled_object_is_refused_unloaded(tmp_path):
    path = tmp_path / "objects.npz"
    np.savez(path, values=np.array([{"x": 1}], dtype=object))
    with pytest.raises(RetinaError, match=f"{path}: array 'values' holds Python objects"):
        read_npz(path, "test file")


def test_an_npz_header_claiming_more_than_the_member_holds_allocates_nothing(tmp_path):
    path = tmp_path / "liar.npz"
    member = io.BytesIO()
    header = {"descr": "<f8", "fortran_order": False, "shape": (10**10,)}
    np.lib.format.write_array_header_1_0(member, header)
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("values.npy", member.getvalue() + bytes(32))
    with pytest.raises(RetinaError, match=f"{path}: array 'values' is cut short .*10000000000"):
        read_npz(path, "test file")


def test_foreign_and_cut_short_archives_are_named(tmp_path):
    path = tmp_path / "a.npz"
    np.savez_compressed(path, values=np.arange(100))
    raw = path.read_bytes()
    for data, message in [
        (b"", "is not a test file"),
        (b"PK\x03\x04" + raw[4:40], "is not a test file"),
        (raw[: len(raw) // 2], "cut short"),
    ]:
        path.write_bytes(data)
        with pytest.raises(RetinaError, match=message) as caught:
            read_npz(path, "test file")
        assert str(path) in str(caught.value)


def test_json_is_bounded_utf8_with_its_depth_measured_before_parsing(tmp_path):
    path = tmp_path / "doc.json"
    assert json_depth('{"a": [1, {"b": "[[[["}]}') == 3
    path.write_bytes(b"[" * 100_000)
    with pytest.raises(RetinaError, match="nested deeper than 32 levels"):
        read_json(path, "test document")
    path.write_bytes(json.dumps({"name": "café"}, ensure_ascii=False).encode())
    assert read_json(path, "test document") == {"name": "café"}
    path.write_bytes('{"name": "café"}'.encode("latin-1"))
    with pytest.raises(RetinaError, match="not UTF-8 text .* save it again as UTF-8"):
        read_json(path, "test document")
    with pytest.raises(RetinaError, match="too large"):
        read_json(path, "test document", max_bytes=4)


def test_fields_name_the_key_what_was_found_and_what_is_expected(tmp_path):
    root = Fields(tmp_path / "f.json", "", {"m": [[1, 2], [3, 4]], "n": -1, "x": 1})
    with pytest.raises(RetinaError, match=r"'m' has shape \(2, 2\), expected 3 x 3"):
        root.array("m", (3, 3))
    with pytest.raises(RetinaError, match=r"'n': must be > 0 \(got -1\)"):
        root.get("n", int, check=lambda v: None if v > 0 else "must be > 0")
    with pytest.raises(RetinaError, match="unknown key.*x"):
        root.done()
    with pytest.raises(RetinaError, match="holds NaN"):
        check_array("f.npz", "a", np.array([1.0, np.nan]))
