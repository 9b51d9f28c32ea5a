"""Schemathesis against the committed openapi/openapi.json, on the app in process (ASGI).

Every operation gets the schema's examples plus generated valid and invalid requests (bounded:
`MAX_EXAMPLES` each), checked with every schemathesis check (`--checks all`): no 5xx, documented
status codes, content types, headers and bodies, invalid data refused and valid data accepted
(but for semantic 413s and 422s), unsupported methods refused.
"""

from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import CHECKS, load_all_checks
from schemathesis.config import SchemathesisConfig

from service.api.app import create_app
from tests.service.support import REPO_ROOT, make_settings

COMMITTED = REPO_ROOT / "openapi" / "openapi.json"
MAX_EXAMPLES = 60
# Every check schemathesis has (`--checks all`). Schema-valid requests may still get the
# documented semantic answers: 413 for a graph over the test app's node limit, 422 for a start
# node missing from the graph or a task the taxonomy cannot parse.
load_all_checks()
ALL_CHECKS = CHECKS.get_all()
# Invalid requests are refused with any documented 4xx, 413 included (a body over the limits).
REFUSED = ["400", "401", "403", "404", "405", "406", "409", "413", "415", "422", "428", "429"]
CONFIG = SchemathesisConfig.from_dict(
    {
        "checks": {
            "positive_data_acceptance": {"expected-statuses": ["2XX", "413", "422"]},
            "negative_data_rejection": {"expected-statuses": REFUSED},
        }
    }
)


# The committed document, answered by an app of our own (schemathesis runs its lifespan, which
# loads the model, on the first request).
schema = schemathesis.openapi.from_path(COMMITTED, config=CONFIG)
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
    case.call_and_validate(checks=ALL_CHECKS)
