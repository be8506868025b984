"""The shared kind and format_version check of the workbench's JSON documents."""

import pytest

from retina_gui.core.errors import RetinaError
from retina_gui.core.storage.documents import check_document


def test_a_document_of_the_kind_and_version_passes():
    document = {"kind": "retina-thing", "format_version": 1, "x": 2}
    assert check_document(document, "retina-thing", 1, "a.json", "thing", "redo it") is document


@pytest.mark.parametrize(
    ("document", "message"),
    [
        ([1, 2], "a.json is not a thing .*'retina-thing'"),
        (None, "is not a thing"),
        ({"kind": "other", "format_version": 1}, "is not a thing"),
        ({"kind": "retina-thing"}, "thing format_version None; this workbench reads 1: redo it"),
        ({"kind": "retina-thing", "format_version": 3}, "format_version 3; .* reads 1: redo it"),
    ],
)
def test_other_documents_are_refused_with_the_file_and_the_fix(document, message):
    with pytest.raises(RetinaError, match=message):
        check_document(document, "retina-thing", 1, "a.json", "thing", "redo it")
