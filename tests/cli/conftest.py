"""The command tests reuse the learning tests' records, and the live tests' team fixture."""

from tests.learning.conftest import appendix_records  # noqa: F401 (a fixture)
from tests.mission.test_live_team import team_box  # noqa: F401 (a fixture)
