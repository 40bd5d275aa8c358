"""The prediction-error method: fit parameters to recorded runs by gradient (the paper's
parameterisation, section II-B), with the uncertainty of the estimate.

- `Experiment`: one recording (`jaxtruck.io.Recording`) as arrays: times, inputs, the
  measured signals and their mask (NaN samples are masked out of the loss).
- Predictions: each run is simulated from its start (output error): straight running at the
  run's initial speed, the recorded inputs replayed (steering and drive slip by cubic Hermite
  interpolation of the samples), or steering replayed with the PI slip controller tracking the
  recorded target speed.
- Loss: the residuals are the masked errors between predicted and measured signals, each signal
  divided by its noise level (`noise_levels`: the recording's `noise` metadata, else estimated
  from the data by `noise_estimate`; so each signal counts by how precisely it is measured,
  whatever its unit and however the runs differ); the loss is half their sum of squares.
- Sensors: a lateral acceleration is predicted where its recording's `sensors` metadata puts
  the accelerometer (`sensor_offsets`, rigid-body kinematics), else at the unit's CoG.
- Free parameters by dotted name; positive ones (`TruckParams.rule_of`) through
  theta = log(p / p_start), the others through theta = (p - p_start) / |p_start| (or p if
  p_start is 0): the optimiser sees numbers of order one.
- Optimisers: Optimistix Levenberg-Marquardt on the residual vector (`method="lm"`, the
  default: least squares is its home; Jacobian by forward mode, one tangent per free
  parameter), Optax L-BFGS (`"lbfgs"`) and Adam (`"adam"`) on the loss (gradient by reverse
  mode). Each optimiser step is one jitted function; the Python loop only logs.
- `FitResult`: the estimate, standard errors and correlations from the Gauss-Newton
  approximation (J^T J of the residuals scaled by the residual variance), fit % per run and
  signal beside its noise-limited cap (`fit_cap`), the loss per step, and `unidentifiable`:
  parameters the data cannot pin down.
- Hybrid models (`learn=`): the weights of a learned residual (`ResidualForces`,
  `SaturationResidual`, ...) are unknowns beside theta, fitted by LM when they are few
  (`LM_MAX_LEARN`), by L-BFGS or Adam otherwise.
"""

from ._experiment import (
    Experiment as Experiment,
    fit_percent as fit_percent,
    fits as fits,
    initial_state as initial_state,
    predict as predict,
    predictions as predictions,
    sensor_offsets as sensor_offsets,
    signal_scales as signal_scales,
)
from ._fit import FitResult as FitResult, fit as fit
from ._noise import (
    FLOOR as FLOOR,
    fit_cap as fit_cap,
    fit_caps as fit_caps,
    noise_estimate as noise_estimate,
    noise_levels as noise_levels,
)
from ._problem import (
    LM_MAX_LEARN as LM_MAX_LEARN,
    Problem as Problem,
    Segments as Segments,
    Transform as Transform,
)
from ._synthetic import (
    MANOEUVRES as MANOEUVRES,
    MEASURED as MEASURED,
    NOISE as NOISE,
    RECORDED as RECORDED,
    expand_free as expand_free,
    manoeuvre as manoeuvre,
    parameter_groups as parameter_groups,
    synthetic_recording as synthetic_recording,
)
