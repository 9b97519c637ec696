"""The command tests reuse the learning tests' records."""

from tests.learning.conftest import appendix_records  # noqa: F401 (a fixture)
