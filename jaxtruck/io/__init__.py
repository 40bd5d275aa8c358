"""Files: parameter sets (TOML), recordings (CSV, npz), results (npz without pickle, JSON),
routes and scenario files, all written atomically; and every file layout as data
(`LAYOUTS`), from which the help, the metadata and the documentation are made.
"""

from ._checks import (
    PLAUSIBLE as PLAUSIBLE,
    SAMPLE_INTERVAL as SAMPLE_INTERVAL,
    SENSOR_SIGNALS as SENSOR_SIGNALS,
    plausible_range as plausible_range,
)
from ._files import (
    WRITING as WRITING,
    atomic_write as atomic_write,
    save_figure as save_figure,
    save_json as save_json,
    save_npz as save_npz,
    save_text as save_text,
)
from ._layouts import (
    FIT_REPORT as FIT_REPORT,
    LAYOUTS as LAYOUTS,
    PAPER_ESTIMATION as PAPER_ESTIMATION,
    PAPER_LIMITS as PAPER_LIMITS,
    PAPER_REPORT as PAPER_REPORT,
    PAPER_SENSITIVITY as PAPER_SENSITIVITY,
    PAPER_STUDY as PAPER_STUDY,
    PLAN as PLAN,
    PREDICT as PREDICT,
    RECORDING as RECORDING,
    SENSITIVITY as SENSITIVITY,
    SIMULATE as SIMULATE,
    WARN as WARN,
    eps_prefix as eps_prefix,
)
from ._params_toml import (
    load_params as load_params,
    params_from_toml as params_from_toml,
    params_to_toml as params_to_toml,
    save_params as save_params,
)
from ._recordings import (
    INPUT_COLUMNS as INPUT_COLUMNS,
    RECORDING_DOC as RECORDING_DOC,
    Recording as Recording,
    RecordingError as RecordingError,
    load_dataset as load_dataset,
    load_recording as load_recording,
    recording_units as recording_units,
    save_recording as save_recording,
)
from ._scenarios import (
    load_route as load_route,
    load_scenario as load_scenario,
    scenario_from as scenario_from,
)
from ._schema import Entry as Entry, Layout as Layout
