"""The paper, reproduced: its studies (each a function returning a `Study` of the arrays its
figures read and the numbers its claims are judged on), the claims with verdicts computed from
a run, and `run`, which does it all into a folder (`jaxtruck paper` calls it).

```python
import jaxtruck.paper
jaxtruck.paper.run("paper", size="quick")  # every figure, report.md, report.json
```
"""

from ._claims import CLAIMS as CLAIMS, Claim as Claim
from ._predictions import prediction_study as prediction_study
from ._report import (
    DIFFERS as DIFFERS,
    NOT_RUN as NOT_RUN,
    REPRODUCED as REPRODUCED,
    render_json as render_json,
    render_markdown as render_markdown,
    verdicts as verdicts,
)
from ._runner import Interrupted as Interrupted, PaperRun as PaperRun, run as run
from ._sensitivity import sensitivity_study as sensitivity_study
from ._sizes import (
    COORDINATES as COORDINATES,
    EPS as EPS,
    FULL as FULL,
    QUICK as QUICK,
    SETTLE as SETTLE,
    TRUTH as TRUTH,
    Sizes as Sizes,
    Study as Study,
    envelope_oscillations as envelope_oscillations,
    lateral_offset as lateral_offset,
    oscillation_count as oscillation_count,
)
from ._stages import (
    STAGES as STAGES,
    STAGES_BY_COST as STAGES_BY_COST,
    adaptation_study as adaptation_study,
    estimation_study as estimation_study,
    run_stage as run_stage,
    truth as truth,
)


def __getattr__(name):  # names that moved out in 0.10 (deprecated)
    from .._compat import renamed

    return renamed(__name__, name)
