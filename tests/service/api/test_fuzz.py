"""Schemathesis against the committed openapi/openapi.json, on the app in process (ASGI).

Every operation gets the schema's examples plus generated valid and invalid requests (bounded:
`MAX_EXAMPLES` each). Checked: no 5xx, every status code is documented for the operation, the
content type and the body match the documented response.
"""

from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from service.api.app import create_app
from tests.service.support import REPO_ROOT, make_settings

COMMITTED = REPO_ROOT / "openapi" / "openapi.json"
MAX_EXAMPLES = 60
CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]


# The committed document, answered by an app of our own (schemathesis runs its lifespan, which
# loads the model, on the first request).
schema = schemathesis.openapi.from_path(COMMITTED)
schema.app = create_app(make_settings(max_nodes=200))


@schema.parametrize()
@settings(
    max_examples=MAX_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=list(HealthCheck),
)
def test_api_conforms_to_its_openapi(case: schemathesis.Case) -> None:
    case.call_and_validate(checks=CHECKS)
