"""The pure core: physics, stability, envelope estimation, configuration, errors (numpy, scipy, PyYAML only).

Nothing here imports rclpy, matplotlib or any other subpackage of sdfric_ros
(the import rules are tested: ``test/test_import_rules.py``).  Modules:

``errors``              the one error family (InputError: exit 2; RuntimeFailure: exit 1)
``contracts``           Outcome and Envelope enums, TypedDicts of the JSON objects
``parameters``          SI parameters with validation, dimensionless groups
``exponential``         cancellation-free exponential functions of the closed form
``slip``                one interval exactly: slip, stick, reversal, the delayed switch
``simulator``           the exact event-driven simulator (scalar)
``batch``               the same, vectorised over parameter grids (``batch_compiled``: numba, the
                        default; ``batch_kernel``: the numpy reference)
``reference``           scipy ``solve_ivp`` with events (tests and benchmarks only)
``stability``           Eq. 3, 14-17, frictionless limits, Eq. 23-24
``describing_function`` section 3.2: the describing-function approximation
``loop_stability``      the delayed PD loop's exact map: spectral radius, kp_max
``loop_limits``         where Eq. 23/24 do not carry over: simulated limits, quantum bounds
``noise``               the position noise and the encoder step, estimated online
``envelope``            the online envelope estimator: runs, rest, half-cycle amplitudes
``extrema``             its sample-level geometry: refined extrema, the rest window
``halfcycles``          its result record, run state and vertex helpers
``halfcycle_fit``       the robust fit of A_{k+1} = r A_k - c with 95 % intervals
``identification``      m, b, fC from position, velocity and torque
``point_analysis``      one point every way (the CLI's JSON) and the one predicted envelope
``run_report``          the keys of a run, an identification, margins
``config``              YAML configurations (paper.yaml and ROS params files)
``diagnostics``         the monitor <-> analyze key contract and value text format
``formatting``          values as text for people
``files``               output paths checked before any computing
``progress``            the progress bar (terminals only)
"""

from sdfric_ros.core.contracts import Envelope, Outcome, TABLE1_VELOCITY_AMPLITUDE
from sdfric_ros.core.errors import (BagError, BagWriteError, ConfigError, InputError, ParameterError, RuntimeFailure,
                                    SdfricError, UsageError)
from sdfric_ros.core.parameters import ControlParameters, DiskParameters, InitialState, dimensionless
from sdfric_ros.core.simulator import SimulationResult, simulate

__all__ = ["Envelope", "Outcome", "TABLE1_VELOCITY_AMPLITUDE", "BagError", "BagWriteError", "ConfigError",
           "InputError", "ParameterError", "RuntimeFailure", "SdfricError", "UsageError", "ControlParameters",
           "DiskParameters", "InitialState", "dimensionless", "SimulationResult", "simulate"]
