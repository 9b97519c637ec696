"""Learning the task networks' tables from mission records by EM (thesis Sec. 6.5, Chapter 10).

- `records`: the `Record` type, the records CSV reader/writer, the Appendix A converter;
- `store`: the knowledge base's SQLite record store;
- `augment`: the thesis's assumptions and facts (Sec. 10.1) as an explicit, optional step;
- `em`: the EM estimator `EMLearner`, its `Sharing` of tables across tasks, and the E-step
  quantities (`expected_counts`, `log_likelihood`, `hidden_posteriors`).

See docs/learning.md.
"""

from bnmrta.learning.augment import THESIS, Augmentation, augment
from bnmrta.learning.em import (
    EMLearner,
    Priors,
    Sharing,
    TaskCounts,
    expected_counts,
    hidden_posteriors,
    log_likelihood,
    task_skills,
)
from bnmrta.learning.records import (
    APPENDIX_A_SKILLS,
    Record,
    parse_records_csv,
    read_appendix_a,
    read_records_csv,
    records_to_csv,
    write_records_csv,
)
from bnmrta.learning.store import (
    append_records,
    import_records_csv,
    load_records,
    read_records,
)

__all__ = [
    "APPENDIX_A_SKILLS",
    "THESIS",
    "Augmentation",
    "EMLearner",
    "Priors",
    "Record",
    "Sharing",
    "TaskCounts",
    "append_records",
    "augment",
    "expected_counts",
    "hidden_posteriors",
    "import_records_csv",
    "load_records",
    "log_likelihood",
    "parse_records_csv",
    "read_appendix_a",
    "read_records",
    "read_records_csv",
    "records_to_csv",
    "task_skills",
    "write_records_csv",
]
