"""risk.core: the shared file checks, the JSON keys, the queue's task names, validated_save."""

from __future__ import annotations

import pytest
from django.core.exceptions import ValidationError

from risk.core import queue
from risk.core.files import local_file
from risk.core.jsonkeys import json_keys


def test_json_keys_are_strings_in_increasing_fragment_count():
    assert list(json_keys({10: 0.1, 2: 0.2, 0: 0.7})) == ["0", "2", "10"]
    assert json_keys({"3": 1.0, 1: 2.0}) == {"1": 2.0, "3": 1.0}


def test_local_file_checks_path_suffix_and_size(tmp_path):
    path = tmp_path / "layer.geojson"
    path.write_text("{}")
    kwargs = dict(max_bytes=100, limit_setting="ROCKRISK_X", suffixes={".geojson"}, formats="Y")
    assert local_file(path, **kwargs) == path
    with pytest.raises(ValidationError, match="only a saved local file"):
        local_file("/vsicurl/http://example.org/x.geojson", **kwargs)
    with pytest.raises(ValidationError, match="no such file"):
        local_file(tmp_path / "missing.geojson", **kwargs)
    other = tmp_path / "layer.txt"
    other.write_text("{}")
    with pytest.raises(ValidationError, match=r"unsupported file type '\.txt'; use Y"):
        local_file(other, **kwargs)
    path.write_text("x" * 101)
    with pytest.raises(ValidationError, match=r"101 bytes, above the limit of 100 bytes \(ROC"):
        local_file(path, **kwargs)


def test_every_queue_name_is_a_registered_task():
    import risk.tasks  # noqa: F401 - registers the tasks
    from rockrisk.celery import app

    for name in queue.TASK_NAMES:
        assert name in app.tasks, name
    assert {name for name in app.tasks if name.startswith("risk.")} == set(queue.TASK_NAMES)


@pytest.mark.django_db(transaction=True)
def test_send_each_publishes_by_name_after_commit(broker_queue):
    from django.db import transaction

    with transaction.atomic():
        queue.send_each(queue.RUN_CHUNK, [3, 1, 2])
        queue.send(queue.CALIBRATION_ADVANCE, 7)
        assert broker_queue.tasks() == []  # nothing before the commit
    assert broker_queue.tasks() == [
        ("risk.run_chunk", (3,)),
        ("risk.run_chunk", (1,)),
        ("risk.run_chunk", (2,)),
        ("risk.calibration_advance", (7,)),
    ]


def test_every_model_keeps_its_table_and_app_label():
    from django.apps import apps

    from risk import models

    # 23 before the pipeline at scale (ChunkOutput, StoredFile: ADR 0012)
    assert len(models.__all__) == 25
    for name in models.__all__:
        model = getattr(models, name)
        assert apps.get_model("risk", name) is model
        assert model._meta.db_table == f"risk_{model._meta.model_name}"
