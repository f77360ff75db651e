"""Shared test helpers: tolerances are explicit at every call."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest

from model.params import ShearerParams, load_params


@pytest.fixture(scope="session")
def params() -> ShearerParams:
    return load_params()


@pytest.fixture(scope="session")
def pv(params: ShearerParams) -> np.ndarray:
    return params.plant_vector()


def assert_close(actual: object, desired: object, *, rtol: float, atol: float = 0.0,
                 err_msg: str = "") -> None:
    """``assert_allclose`` with the tolerances spelled out at every call site."""
    np.testing.assert_allclose(np.asarray(actual), np.asarray(desired), rtol=rtol, atol=atol,
                               err_msg=err_msg)


@pytest.fixture(scope="session", autouse=True)
def _every_report_meets_its_schema() -> Iterator[object]:
    """Validate every report.json the suite writes against report/report.schema.json.

    ``report.build.report_json`` renders each report.json (library and CLI alike); it is
    wrapped for the whole session so that a report off its schema fails the test that
    wrote it.
    """
    import json

    import jsonschema

    from report import build
    from report.schema import schema

    validator = jsonschema.Draft202012Validator(schema())
    real = build.report_json

    def checked(doc: dict[str, object]) -> str:
        text = real(doc)
        errors = sorted(validator.iter_errors(json.loads(text)), key=lambda e: list(e.path))
        if errors:
            where = "/".join(str(p) for p in errors[0].absolute_path)
            raise AssertionError(f"report.json off its schema at {where or '(top)'}: "
                                 f"{errors[0].message[:300]} ({len(errors)} errors)")
        return text

    mp = pytest.MonkeyPatch()
    mp.setattr(build, "report_json", checked)
    yield checked
    mp.undo()
